"""Camera frames in the dataset store: PNG bytes, deduplicated by sha256.

Every function takes the caller's session and works inside the caller's transaction, so a frame
is written together with the step or example that uses it, or not at all.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict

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
    if not png.startswith(b"\x89PNG\r\n\x1a\n") or png[12:16] != b"IHDR":
        raise InvalidRequest("frame is not a PNG image")
    # Check the size the header declares before decoding: a small file can claim gigapixels.
    width, height = int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")
    if width * height > MAX_FRAME_PIXELS:
        raise InvalidRequest(f"frame of {width}x{height} pixels is larger than 1920x1080")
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
    # Key-share lock (PostgreSQL): a concurrent delete_orphans cannot delete the frame between
    # this look-up and the insert of the row that will use it.
    frame = session.scalar(select(Frame).where(Frame.sha256 == digest)
                           .with_for_update(read=True, key_share=True))
    if frame is not None:
        return frame
    try:
        with session.begin_nested():  # a concurrent writer may insert the same frame
            frame = Frame(sha256=digest, png=png, width=width, height=height)
            session.add(frame)
    except IntegrityError:
        frame = session.scalar(select(Frame).where(Frame.sha256 == digest)
                               .with_for_update(read=True, key_share=True))
        assert frame is not None
    return frame


def frame_digest(session: Session, frame_id: int) -> str | None:
    """The sha256 of a stored frame (without loading its bytes); ``None`` if there is none."""
    return session.scalar(select(Frame.sha256).where(Frame.id == frame_id))


def frame_png(session: Session, frame_id: int) -> tuple[str, bytes] | None:
    """The sha256 and PNG bytes of a stored frame; ``None`` if there is none."""
    row = session.execute(select(Frame.sha256, Frame.png).where(Frame.id == frame_id)).first()
    return (row[0], row[1]) if row is not None else None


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
    for frame_id in sorted(f for f in frame_ids if f is not None):  # one lock order for all
        # Lock first (PostgreSQL): a writer that found this frame by its sha256 holds a key-share
        # lock on it until it commits, and its new reference is visible once we get the lock.
        if session.scalar(select(Frame.id).where(Frame.id == frame_id).with_for_update()) is None:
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


class ThumbnailCache:
    """Thumbnails of recently served frames by sha256 (a frame, and so its thumbnail, never
    changes), so that a page of step thumbnails does not decode every PNG again."""

    def __init__(self, capacity: int = 512) -> None:
        self.capacity = capacity
        self._items: OrderedDict[str, bytes] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, sha256: str) -> bytes | None:
        with self._lock:
            jpeg = self._items.get(sha256)
            if jpeg is not None:
                self._items.move_to_end(sha256)
            return jpeg

    def put(self, sha256: str, jpeg: bytes) -> None:
        with self._lock:
            self._items[sha256] = jpeg
            self._items.move_to_end(sha256)
            while len(self._items) > self.capacity:
                self._items.popitem(last=False)
