"""The wrist-camera stream: renders only while someone looks, never faster than the frame rate.

A frame costs 40-140 ms of CPU to render, so nothing is rendered in the background unless a
stream client is connected. Each rendered frame is JPEG-encoded once and cached; every stream
client and frame request shares it.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

import cv2
import numpy as np

from sim_backend.robot import Robot, RobotError

log = logging.getLogger(__name__)


def encode_image(rgb: np.ndarray, fmt: str, jpeg_quality: int = 85) -> bytes:
    """``rgb`` (H x W x 3 uint8) as JPEG or PNG bytes."""
    bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    if fmt == "jpeg":
        ok, data = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality])
    elif fmt == "png":
        ok, data = cv2.imencode(".png", bgr)
    else:
        raise ValueError(f"unknown image format {fmt!r}")
    if not ok:
        raise RuntimeError(f"could not encode a {fmt} image")
    return data.tobytes()


@dataclass
class EncodedFrame:
    seq: int
    rgb: np.ndarray
    jpeg: bytes
    sim_time: float
    captured_at: float
    """``time.monotonic()`` just before the scene was captured."""
    _png: bytes | None = field(default=None, repr=False)

    def png(self) -> bytes:
        if self._png is None:
            self._png = encode_image(self.rgb, "png")
        return self._png


class CameraStream:
    """Frames of ``robot``'s wrist camera, rendered on demand at no more than ``fps``."""

    def __init__(self, robot: Robot, fps: float, jpeg_quality: int = 85) -> None:
        self.robot = robot
        self.period = 1.0 / fps
        self.jpeg_quality = jpeg_quality
        self.frames_rendered = 0
        self._render_lock = threading.Lock()
        self._state_lock = threading.Lock()
        self._latest: EncodedFrame | None = None
        self._last_render_start = -float("inf")
        self._consumers = 0
        self._thread: threading.Thread | None = None
        self._closed = threading.Event()

    @property
    def latest(self) -> EncodedFrame | None:
        return self._latest

    @property
    def consumers(self) -> int:
        return self._consumers

    def frame(self, newer_than: float | None = None) -> EncodedFrame:
        """A frame of the scene captured after ``newer_than`` (monotonic clock; default now).

        Concurrent callers share one render; renders are spaced at least one frame period apart.
        """
        newer_than = time.monotonic() if newer_than is None else newer_than
        with self._render_lock:
            latest = self._latest
            if latest is not None and latest.captured_at >= newer_than:
                return latest
            return self._render_locked()

    def _render_locked(self) -> EncodedFrame:
        if self._closed.is_set():
            raise RobotError("the camera stream is closed")
        delay = self._last_render_start + self.period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        captured_at = self._last_render_start = time.monotonic()
        camera = self.robot.capture_frame(include_depth=False)
        frame = EncodedFrame(
            seq=self.frames_rendered + 1,
            rgb=camera.rgb,
            jpeg=encode_image(camera.rgb, "jpeg", self.jpeg_quality),
            sim_time=camera.time,
            captured_at=captured_at,
        )
        self.frames_rendered += 1
        self._latest = frame
        return frame

    # -- continuous rendering while stream clients are connected -----------------------------
    @contextlib.contextmanager
    def consumer(self) -> Iterator[CameraStream]:
        """Keep frames coming (at the frame rate) for as long as the block runs."""
        with self._state_lock:
            if self._closed.is_set():
                raise RobotError("the camera stream is closed")
            self._consumers += 1
            if self._thread is None:
                self._thread = threading.Thread(target=self._render_loop, name="cobot-camera",
                                                daemon=True)
                self._thread.start()
        try:
            yield self
        finally:
            with self._state_lock:
                self._consumers -= 1

    def _render_loop(self) -> None:
        log.debug("camera stream started")
        failures = 0
        while not self._closed.is_set():
            with self._state_lock:
                if self._consumers == 0:
                    self._thread = None
                    break
            try:
                self.frame()  # spaced by the frame period inside
                failures = 0
            except RobotError as exc:
                failures += 1
                if failures == 1:
                    log.warning("camera stream could not render: %s", exc)
                self._closed.wait(min(2.0, 0.1 * failures))
        log.debug("camera stream stopped (%d frames rendered in total)", self.frames_rendered)

    def close(self) -> None:
        self._closed.set()
        with self._state_lock:
            thread = self._thread
        if thread is not None:
            thread.join(timeout=5)
