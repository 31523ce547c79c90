"""What the wrist camera's depth says about the approach, in the end-effector frame.

The Smart grasp controller comes down on the object along the demonstrated approach. When the
heat map has led it to a look-alike that stands much taller than the demonstrated object (a mug
where a jenga block was demonstrated), the hand lands on it and the approach stalls. Before
coming down, the controller looks at the depth around the point the fingertips will reach
(:func:`approach_clearance`): where the open fingers come down, and under the palm. Something
rising there above what the fingers can pass would take the hand: it is not the object of the
demonstration (or not graspable as demonstrated), and the controller looks elsewhere.

Image conventions are the camera's (:class:`sim_backend.camera.WristCameraSpec`): image right is
the end effector's +y, image down its -x; depth is metres along the optical axis; pixel centres
at integer coordinates.
"""

from __future__ import annotations

import math

import numpy as np

from sim_backend.camera import WristCameraSpec

FINGER_ZONE = (0.037, 0.052, 0.012)
"""Where the open fingers come down, end-effector frame relative to the grasp point: ``|y|``
from the first to the second value (the finger pads at 4 cm, 1 cm thick), ``|x|`` up to the third."""
PALM_ZONE = (0.07, 0.03)
"""Under the hand: ``|y|`` and ``|x|`` up to these, metres (the Panda hand is about 21 x 6 cm, its
bottom lowest in the middle, between the fingers)."""
TOP_PERCENTILE = 99.5
"""The highest reading of a zone but for stray pixels."""


def _axes(camera: WristCameraSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The camera's position, optical axis, image-right and image-down directions, EE frame."""
    eye, forward, up = camera.camera_in_ee()
    right = np.cross(forward, up)
    if right[1] < 0:  # image right is the end effector's +y
        right = -right
    return eye, forward, right, -up


def focal_px(camera: WristCameraSpec, height: int) -> float:
    return (height / 2) / math.tan(math.radians(camera.vertical_fov_deg) / 2)


def project(point: np.ndarray, camera: WristCameraSpec, width: int,
            height: int) -> tuple[float, float, float]:
    """Pixel (x, y) of a point given in the end-effector frame, and its depth (metres along the
    optical axis; not positive: behind the camera)."""
    eye, forward, right, down = _axes(camera)
    relative = np.asarray(point, float) - eye
    depth = float(relative @ forward)
    if depth <= 1e-6:
        return float("nan"), float("nan"), depth
    f = focal_px(camera, height)
    return ((width - 1) / 2 + f * float(relative @ right) / depth,
            (height - 1) / 2 + f * float(relative @ down) / depth, depth)


def lift(depth: np.ndarray, camera: WristCameraSpec, rows: slice, cols: slice) -> np.ndarray:
    """The pixels ``depth[rows, cols]`` as points in the end-effector frame (N x 3, metres)."""
    height, width = depth.shape
    eye, forward, right, down = _axes(camera)
    f = focal_px(camera, height)
    ys, xs = np.mgrid[rows, cols]
    distance = depth[rows, cols].astype(float).reshape(-1, 1)
    u = ((xs.reshape(-1) - (width - 1) / 2) / f)[:, None]
    v = ((ys.reshape(-1) - (height - 1) / 2) / f)[:, None]
    return eye[None, :] + distance * (forward[None, :] + u * right[None, :] + v * down[None, :])


def approach_clearance(depth: np.ndarray, camera: WristCameraSpec,
                       grasp_point: np.ndarray) -> tuple[float, float] | None:
    """How far the highest surfaces seen under the palm and where the open fingers come down
    rise above ``grasp_point`` (end-effector frame: where the fingertips will be at the end of
    the approach), metres against the approach axis: ``(palm, fingers)``; ``None`` if the point
    is not in view."""
    height, width = depth.shape
    x, y, distance = project(grasp_point, camera, width, height)
    if not (0 <= x < width and 0 <= y < height):
        return None
    reach = max(FINGER_ZONE[1], *PALM_ZONE) * 1.2
    radius = max(1, int(round(reach * focal_px(camera, height) / distance)))
    rows = slice(max(0, int(y) - radius), min(height, int(y) + radius + 1))
    cols = slice(max(0, int(x) - radius), min(width, int(x) + radius + 1))
    points = lift(depth, camera, rows, cols) - np.asarray(grasp_point, float)
    across, along_fingers, rise = np.abs(points[:, 0]), np.abs(points[:, 1]), -points[:, 2]
    palm = (along_fingers <= PALM_ZONE[0]) & (across <= PALM_ZONE[1])
    fingers = ((along_fingers >= FINGER_ZONE[0]) & (along_fingers <= FINGER_ZONE[1])
               & (across <= FINGER_ZONE[2]))

    def highest(mask: np.ndarray) -> float:
        return float(np.percentile(rise[mask], TOP_PERCENTILE)) if mask.any() else float("-inf")

    return highest(palm), highest(fingers)
