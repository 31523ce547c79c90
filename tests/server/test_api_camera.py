"""Wrist camera endpoints: /api/camera/frame and the MJPEG /api/camera/stream."""

from __future__ import annotations

import re
import time

import cv2
import numpy as np
import pytest

pytestmark = pytest.mark.usefixtures("ready_robot")

FRAME_SHAPE = (480, 640, 3)


def decode(data: bytes) -> np.ndarray:
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert image is not None, "not a decodable image"
    return image


PART_HEADER = re.compile(rb"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: (\d+)\r\n\r\n")


class MjpegReader:
    """Splits a multipart/x-mixed-replace response into its JPEG payloads."""

    def __init__(self, response) -> None:
        self._chunks = response.iter_bytes()
        self._buffer = b""

    def read(self, count: int) -> list[bytes]:
        parts: list[bytes] = []
        while len(parts) < count:
            match = PART_HEADER.search(self._buffer)
            if match and len(self._buffer) >= match.end() + int(match.group(1)):
                start, size = match.end(), int(match.group(1))
                parts.append(self._buffer[start:start + size])
                self._buffer = self._buffer[start + size:]
                continue
            try:
                self._buffer += next(self._chunks)
            except StopIteration:
                break
        return parts


def wait_for_no_consumers(camera, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while camera.consumers and time.monotonic() < deadline:
        time.sleep(0.02)
    assert camera.consumers == 0


@pytest.mark.parametrize("fmt", ["jpeg", "png"])
def test_frame_is_a_decodable_image_of_the_camera_size(client, fmt):
    response = client.get("/api/camera/frame", params={"format": fmt})
    assert response.status_code == 200
    assert response.headers["content-type"] == f"image/{fmt}"
    image = decode(response.content)
    assert image.shape == FRAME_SHAPE and image.dtype == np.uint8
    assert image.std() > 5  # a rendered scene, not a blank image


def test_png_frame_is_lossless(client, service):
    png = decode(client.get("/api/camera/frame", params={"format": "png"}).content)
    rgb = service.camera.latest.rgb
    np.testing.assert_array_equal(cv2.cvtColor(png, cv2.COLOR_BGR2RGB), rgb)


def test_unknown_frame_format_is_422(client):
    response = client.get("/api/camera/frame", params={"format": "bmp"})
    assert response.status_code == 422 and "format" in response.json()["detail"]


def test_frame_shows_the_scene_as_it_is_after_an_edit(client):
    # The ready pose looks down at the table around x = 0.3 m in front of the robot.
    client.post("/api/scene/reset", json={"preset": "empty"}).raise_for_status()
    empty = decode(client.get("/api/camera/frame").content).astype(float)
    client.post("/api/scene/objects", json={"kind": "cube_small.urdf", "name": "block",
                                            "position": [0.29, 0.0]}).raise_for_status()
    with_cube = decode(client.get("/api/camera/frame").content).astype(float)
    changed = np.abs(with_cube - empty).max(axis=2) > 40
    assert changed.mean() > 0.01  # the cube covers a visible part of the image


def test_mjpeg_stream_yields_decodable_frames_and_stops_rendering_when_closed(client, service):
    camera = service.camera
    wait_for_no_consumers(camera)
    idle_count = camera.frames_rendered
    time.sleep(0.3)
    assert camera.frames_rendered == idle_count  # nobody looks: nothing is rendered
    with client.stream("GET", "/api/camera/stream") as response:
        assert response.status_code == 200
        assert response.headers["content-type"] == "multipart/x-mixed-replace; boundary=frame"
        parts = MjpegReader(response).read(3)
    assert len(parts) == 3
    for jpeg in parts:
        assert decode(jpeg).shape == FRAME_SHAPE
    assert camera.frames_rendered >= idle_count + 3
    wait_for_no_consumers(camera)
    time.sleep(0.3)  # let a render that was under way finish
    stopped_count = camera.frames_rendered
    time.sleep(0.5)
    assert camera.frames_rendered == stopped_count


def test_the_camera_model_says_where_the_image_centre_looks(client):
    """A scripting user can compute what the camera sees: the optical axis from the mount crosses
    the approach axis at the convergence distance, and the intrinsics fit the frame's size."""
    import math

    import numpy as np

    info = client.get("/api/camera/info").json()
    assert (info["width"], info["height"]) == (640, 480)
    assert info["fx"] == pytest.approx(
        info["height"] / 2 / math.tan(math.radians(info["vertical_fov_deg"]) / 2))
    eye, axis = np.array(info["mount_position"]), np.array(info["optical_axis"])
    t = -eye[0] / axis[0]  # where the optical axis meets the EE's approach (z) axis
    assert eye[1] + t * axis[1] == pytest.approx(0.0, abs=1e-9)
    assert eye[2] + t * axis[2] == pytest.approx(info["convergence_distance"], abs=1e-9)
    assert np.dot(axis, info["image_up"]) == pytest.approx(0.0, abs=1e-9)
