"""The wrist camera: where it sits on the hand, and a renderer that runs in its own process.

Rendering a 640x480 frame costs tens of milliseconds on a CPU. Doing it in the physics thread
would stall the simulation for that long, so frames are rendered by a child process that keeps a
visual copy of the scene (same URDFs) and receives, per frame, the joint positions and object
poses of the instant the frame is taken. The child tries pybullet's EGL renderer plugin (Mesa's
CPU rasteriser here) and falls back to TinyRenderer; the plugin switches the renderer of a whole
physics client, which is one more reason it lives in a client of its own.
"""

from __future__ import annotations

import logging
import math
import os
import pickle
import select
import struct
import subprocess
import sys
import threading
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sim_backend.robot import RobotError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class WristCameraSpec:
    """Mounting and optics of the wrist camera.

    The camera sits on the side of the hand, ``mount_offset`` metres from the grasp point in the
    end-effector frame, and is tilted so that its optical axis crosses the approach axis
    ``convergence_distance`` metres beyond the grasp point: hovering that far above an object puts
    it in the centre of the image. Image axes map to end-effector axes as: image right = EE +y,
    image down = EE -x.
    """

    width: int = 640
    height: int = 480
    vertical_fov_deg: float = 42.5
    """About an Intel RealSense D435 colour sensor (69 x 42.5 degrees at 16:9)."""
    near: float = 0.02
    far: float = 2.0
    mount_offset: tuple[float, float, float] = (0.05, 0.0, -0.07)
    convergence_distance: float = 0.30

    def camera_in_ee(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Camera position, viewing direction and image-up direction in the EE frame."""
        eye = np.array(self.mount_offset, dtype=float)
        target = np.array([0.0, 0.0, self.convergence_distance])
        forward = target - eye
        forward /= np.linalg.norm(forward)
        up = np.array([1.0, 0.0, 0.0])
        up -= forward * float(up @ forward)
        up /= np.linalg.norm(up)
        return eye, forward, up

    def view_matrix(self, ee_position: Sequence[float], ee_orientation: Sequence[float]) -> list[float]:
        import pybullet as p

        rot = np.array(p.getMatrixFromQuaternion(ee_orientation)).reshape(3, 3)
        eye, forward, up = self.camera_in_ee()
        eye_w = np.asarray(ee_position) + rot @ eye
        return list(p.computeViewMatrix(eye_w, eye_w + rot @ forward, rot @ up))

    def light_direction(self, ee_orientation: Sequence[float]) -> list[float]:
        """Toward the light, base frame. The light is a ring around the lens, so every shadow
        falls behind what casts it, out of the camera's sight."""
        import pybullet as p

        rot = np.array(p.getMatrixFromQuaternion(ee_orientation)).reshape(3, 3)
        return list(-(rot @ self.camera_in_ee()[1]))

    def projection_matrix(self, width: int | None = None, height: int | None = None) -> list[float]:
        import pybullet as p

        w, h = width or self.width, height or self.height
        return list(p.computeProjectionMatrixFOV(self.vertical_fov_deg, w / h, self.near, self.far))

    def linear_depth(self, zbuffer: np.ndarray) -> np.ndarray:
        """OpenGL depth buffer (0..1) to metres along the optical axis."""
        n, f = self.near, self.far
        return (f * n / (f - (f - n) * zbuffer)).astype(np.float32)

    @property
    def horizontal_fov_deg(self) -> float:
        half = math.radians(self.vertical_fov_deg) / 2
        return math.degrees(2 * math.atan(math.tan(half) * self.width / self.height))


# ---------------------------------------------------------------------------------------------
# The render process: ``python -m sim_backend.render_worker``, framed pickles over its stdin/stdout
# ---------------------------------------------------------------------------------------------

_HEADER = struct.Struct("<Q")


def write_message(fd: int, message) -> None:
    data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(_HEADER.pack(len(data)) + data)
    while view:
        written = os.write(fd, view)
        view = view[written:]


def read_message(fd: int, timeout: float | None = None):
    header = _read_exactly(fd, _HEADER.size, timeout)
    (size,) = _HEADER.unpack(header)
    return pickle.loads(_read_exactly(fd, size, timeout))


def _read_exactly(fd: int, size: int, timeout: float | None) -> bytes:
    chunks, remaining = [], size
    while remaining:
        if timeout is not None:
            ready, _, _ = select.select([fd], [], [], timeout)
            if not ready:
                raise TimeoutError("no answer from the camera renderer")
        chunk = os.read(fd, min(remaining, 1 << 20))
        if not chunk:
            raise EOFError("the camera renderer closed its pipe")
        chunks.append(chunk)
        remaining -= len(chunk)
    return b"".join(chunks)


class RenderProcess:
    """Parent-side handle of the render child. Thread-safe; restarts the child if it died."""

    def __init__(self, robot_urdf: str, renderer: str = "auto", timeout: float = 30.0) -> None:
        self.robot_urdf = robot_urdf
        self.renderer_choice = renderer
        self.timeout = timeout
        self.renderer_name: str | None = None
        self._lock = threading.Lock()
        self._proc: subprocess.Popen | None = None
        self._scene_version = -1

    def start(self) -> None:
        with self._lock:
            self._start_locked()

    def _start_locked(self) -> None:
        if self._proc is not None and self._proc.poll() is None:
            return
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "sim_backend.render_worker", self.robot_urdf, self.renderer_choice],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
        )
        try:
            status, self.renderer_name = read_message(self._proc.stdout.fileno(), self.timeout)
        except (EOFError, TimeoutError, OSError):
            self._kill_locked()
            raise RobotError("the camera renderer did not start") from None
        self._scene_version = -1
        log.info("wrist camera renderer started (%s)", self.renderer_name)

    def render(self, scene_version: int, visual_bodies, joints, poses, view, proj, light, width,
               height, want_depth: bool) -> tuple[np.ndarray, np.ndarray | None]:
        with self._lock:
            for attempt in (0, 1):
                try:
                    self._start_locked()
                    if scene_version != self._scene_version:
                        self._request(("scene", visual_bodies))
                        self._scene_version = scene_version
                    return self._request(("render", joints, poses, view, proj, light, width, height,
                                          want_depth))
                except (EOFError, TimeoutError, BrokenPipeError, OSError):
                    log.warning("camera renderer died; restarting it")
                    self._kill_locked()
                    if attempt:
                        raise RobotError("the camera renderer keeps failing") from None
            raise AssertionError("unreachable")

    def _request(self, message):
        assert self._proc is not None
        write_message(self._proc.stdin.fileno(), message)
        status, payload = read_message(self._proc.stdout.fileno(), self.timeout)
        if status != "ok":
            raise RobotError(f"camera renderer failed: {payload}")
        return payload

    def _kill_locked(self) -> None:
        if self._proc is not None:
            self._proc.kill()
            self._proc.wait(timeout=5)
            for pipe in (self._proc.stdin, self._proc.stdout):
                pipe.close()
        self._proc = None

    def close(self) -> None:
        with self._lock:
            if self._proc is None:
                return
            try:
                write_message(self._proc.stdin.fileno(), ("quit",))
                self._proc.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):
                pass
            self._kill_locked()
