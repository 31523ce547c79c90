"""CameraStream on its own, with a stand-in robot whose frames cost nothing to render."""

from __future__ import annotations

import threading
import time

import cv2
import numpy as np
import pytest

from server.services.camera import CameraStream
from sim_backend.robot import CameraFrame, Pose


class InstantCamera:
    def __init__(self) -> None:
        self.captures = 0
        self.lock = threading.Lock()

    def capture_frame(self, include_depth: bool = True) -> CameraFrame:
        with self.lock:
            self.captures += 1
            value = self.captures % 256
        rgb = np.full((48, 64, 3), value, np.uint8)
        return CameraFrame(rgb=rgb, depth=None, time=float(value), ee_pose=Pose((0.0, 0.0, 0.0)))


@pytest.fixture
def camera():
    stream = CameraStream(InstantCamera(), fps=10)
    yield stream
    stream.close()


def test_nothing_is_rendered_without_consumers(camera):
    time.sleep(0.3)
    assert camera.robot.captures == 0 and camera.latest is None


def test_consumer_gets_frames_at_no_more_than_the_frame_rate(camera):
    with camera.consumer():
        time.sleep(1.0)
    # 10 fps for one second: about 10 renders, even though each one is instant.
    assert 8 <= camera.robot.captures <= 12


def test_rendering_stops_when_the_last_consumer_leaves(camera):
    with camera.consumer():
        with camera.consumer():
            time.sleep(0.3)
        time.sleep(0.3)
        assert camera.consumers == 1
    time.sleep(0.2)
    count = camera.robot.captures
    time.sleep(0.5)
    assert camera.robot.captures == count and camera.consumers == 0


def test_frame_is_captured_after_the_request_and_shared_by_concurrent_callers(camera):
    first = camera.frame()
    second = camera.frame()
    assert second.seq == first.seq + 1  # a new request never gets an older capture
    assert second.captured_at - first.captured_at >= camera.period - 1e-3
    results = []
    asked_at = time.monotonic()
    threads = [threading.Thread(target=lambda: results.append(camera.frame(newer_than=asked_at)))
               for _ in range(5)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert {r.seq for r in results} == {second.seq + 1}  # one render served all five


def test_frames_are_encoded_once_as_jpeg_and_on_demand_as_png(camera):
    frame = camera.frame()
    jpeg = cv2.imdecode(np.frombuffer(frame.jpeg, np.uint8), cv2.IMREAD_COLOR)
    png = cv2.imdecode(np.frombuffer(frame.png(), np.uint8), cv2.IMREAD_COLOR)
    assert jpeg.shape == png.shape == (48, 64, 3)
    np.testing.assert_array_equal(png, frame.rgb[:, :, ::-1])


def test_closed_stream_refuses_consumers(camera):
    camera.close()
    with pytest.raises(Exception, match="closed"):
        with camera.consumer():
            pass
