"""Camera frames in the dataset store: PNG bytes, deduplicated by sha256.

Every function takes the caller's session and works inside the caller's transaction, so a frame
is written together with the step or example that uses it, or not at all.
"""

from __future__ import annotations

import hashlib

import cv2
import numpy as np
from sqlalchemy import exists, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from server.db.models import Example, Frame, Step
from server.errors import InvalidRequest

THUMBNAIL_SIDE = 160
MAX_FRAME_PIXELS = 1920 * 1080


def encode_png(rgb: np.ndarray) -> bytes:
    """An RGB ``H x W x 3`` uint8 image as PNG bytes (fast compression: frames are written
    while the operator waits)."""
    ok, data = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise RuntimeError("could not encode the frame as PNG")
    return data.tobytes()


def decode_png(png: bytes) -> np.ndarray:
    """PNG bytes to an RGB image; :class:`InvalidRequest` if they are not a decodable colour
    image of a sane size."""
    if not png.startswith(b"\x89PNG\r\n\x1a\n"):
        raise InvalidRequest("frame is not a PNG image")
    bgr = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise InvalidRequest("frame PNG could not be decoded")
    if bgr.shape[0] * bgr.shape[1] > MAX_FRAME_PIXELS:
        raise InvalidRequest(f"frame of {bgr.shape[1]}x{bgr.shape[0]} pixels is larger than 1920x1080")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def sha256_hex(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def store_png(session: Session, png: bytes, width: int, height: int) -> Frame:
    """The stored frame with these PNG bytes, added if it is new."""
    digest = sha256_hex(png)
    frame = session.scalar(select(Frame).where(Frame.sha256 == digest))
    if frame is not None:
        return frame
    try:
        with session.begin_nested():  # a concurrent writer may insert the same frame
            frame = Frame(sha256=digest, png=png, width=width, height=height)
            session.add(frame)
    except IntegrityError:
        frame = session.scalar(select(Frame).where(Frame.sha256 == digest))
        assert frame is not None
    return frame


def store_rgb(session: Session, rgb: np.ndarray) -> Frame:
    return store_png(session, encode_png(rgb), width=rgb.shape[1], height=rgb.shape[0])


def thumbnail_jpeg(png: bytes, side: int = THUMBNAIL_SIDE, quality: int = 80) -> bytes:
    """A small JPEG of a stored frame, at most ``side`` pixels on its longer side."""
    bgr = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    h, w = bgr.shape[:2]
    scale = side / max(h, w)
    if scale < 1:
        bgr = cv2.resize(bgr, (max(1, round(w * scale)), max(1, round(h * scale))),
                         interpolation=cv2.INTER_AREA)
    ok, data = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError("could not encode the thumbnail")
    return data.tobytes()


def delete_orphans(session: Session, frame_ids: set[int]) -> int:
    """Delete those of ``frame_ids`` that no step or example uses any more; returns how many."""
    deleted = 0
    for frame_id in frame_ids:
        if frame_id is None:
            continue
        used = session.scalar(select(
            exists().where(Step.frame_id == frame_id) | exists().where(Example.frame_id == frame_id)))
        if not used:
            frame = session.get(Frame, frame_id)
            if frame is not None:
                session.delete(frame)
                deleted += 1
    session.flush()
    return deleted
