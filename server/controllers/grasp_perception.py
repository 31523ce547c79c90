"""What the Smart grasp controller sees (seed 001, section 4.3): pure functions of a wrist frame,
the step's GraspNet and its heat maps, with no robot and no loop, so that each can be tested on a
frame alone. The control law that acts on them is :mod:`server.controllers.grasp_servo`.

Image conventions: pixels (x right, y down), the GraspNet's cells by
:func:`workers.graspnet.cell_to_pixel`; angles in radians, an object's ``phi`` counter-clockwise on
the image from the demonstration, within +-45 deg (the network's range).

Rotation within the wrist's limits. Objects may lie turned by up to +-160 deg, but the network
reads angles only within +-45 deg (its labels are clamped there), and the last joint turns +-166
deg in all, so from a demonstration with the wrist far from the middle of its range the robot
cannot always turn the short way round. The controller therefore first measures how far the
object lies turned, all the way round, by turning the object's window in software and reading it
again (:func:`turn_candidates`), and plans the turn the wrist has room for (:func:`plan_turn`):
the short way, the long way, or, as section 6 suggests, half a turn less with the object then seen
*mirrored* (turned by 180 deg): a parallel gripper grasps an object turned by ``t`` the same as
one turned by ``t - 180 deg`` (right for grasps at the object's centre). Near the planned turn it
aligns on the mean of nine such readings, steadier than one (:func:`fine_turn`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import torch

from workers.dataset import rotated_windows
from workers.graspnet import CROP, PHI_LIMIT, GraspNet, cell_to_pixel, decode_angle, frame_to_tensor

TRACK_RADIUS_PX = 64.0
"""Once the servo has found the object, it follows the best window within this many pixels of
where it saw the object last (the object moves less than that between two frames), so another
object in view cannot take over."""
WRIST_JOINT = 6
WRIST_LIMIT = 2.8973
"""Franka's joint 7 limit, rad (either way)."""


class Reading(NamedTuple):
    """Where the network sees the object in a frame."""

    x: float
    """Image position of the best window's centre, px (sub-cell)."""
    y: float
    q: float
    phi: float
    """Angle by which the object appears turned, rad, in [-pi/4, pi/4] (of the reading used)."""
    row: int
    col: int


def plateau_centre(q_map: np.ndarray, row: int, col: int, radius: int = 2) -> tuple[float, float]:
    """Sub-cell position (row, col) of the maximum at ``(row, col)``: the centroid of the cells
    around it by how far their Q rises above half the maximum, taken again around the first
    centroid (the arg-max may sit at the plateau's edge). A trained map is often saturated (Q = 1.0)
    over a few neighbouring cells, where a parabola through the maximum says nothing and the
    arg-max jumps between them from frame to frame; the plateau's centroid stays put."""
    floor = 0.5 * q_map[row, col]
    centre = (float(row), float(col))
    for _ in range(2):
        r, c = int(round(centre[0])), int(round(centre[1]))
        r0, c0 = max(r - radius, 0), max(c - radius, 0)
        patch = q_map[r0:r + radius + 1, c0:c + radius + 1]
        weights = np.clip(patch - floor, 0.0, None)
        total = float(weights.sum())
        if total <= 0.0:
            break
        rows, cols = np.mgrid[r0:r0 + patch.shape[0], c0:c0 + patch.shape[1]]
        centre = float((weights * rows).sum() / total), float((weights * cols).sum() / total)
    return centre


def read_frame(model: GraspNet, rgb: np.ndarray, near: tuple[float, float] | None = None,
               radius_px: float = TRACK_RADIUS_PX) -> tuple[Reading, np.ndarray, np.ndarray]:
    """Run the network on a frame; returns the reading and the (q, angle) maps. With ``near``
    (x, y), the best window within ``radius_px`` of it: the object being servoed on, not another
    one elsewhere in view."""
    x = frame_to_tensor(rgb)
    if model.features[0].weight.is_contiguous(memory_format=torch.channels_last):
        x = x.contiguous(memory_format=torch.channels_last)
    with torch.inference_mode():
        out = model(x)[0]
    q_map = out[0].numpy()
    angle_map = decode_angle(out[1], out[2]).numpy()
    search = q_map
    if near is not None:
        rows, cols = np.mgrid[:q_map.shape[0], :q_map.shape[1]]
        cx, cy = cell_to_pixel(rows, cols)
        inside = np.maximum(np.abs(cx - near[0]), np.abs(cy - near[1])) <= radius_px
        if inside.any():
            search = np.where(inside, q_map, -np.inf)
    row, col = np.unravel_index(int(np.argmax(search)), q_map.shape)
    px, py = cell_to_pixel(*plateau_centre(q_map, row, col))
    return (Reading(px, py, float(q_map[row, col]), float(angle_map[row, col]), int(row), int(col)),
            q_map, angle_map)


TURN_SEARCH_STEPS = 36
"""Turns of the object's window tried to find how far the object lies turned (every 10 deg)."""
FINE_TURN_RAD = math.radians(20)
"""Closer than this to the planned turn, the servo turns by the network's reading at the object."""


def wrap_angle(angle: float) -> float:
    return math.remainder(angle, 2 * math.pi)


def turn_estimates(model: GraspNet, rgb: np.ndarray, x: float, y: float, betas: torch.Tensor,
                   min_quality: float = 0.3) -> list[float]:
    """The turns (rad) the object whose window is centred at ``(x, y)`` needs, one from each turn
    ``beta`` of the window for which the network's reading is within range (see
    :func:`turn_candidates`)."""
    reach = math.ceil(CROP / math.sqrt(2)) + 2  # a turned window's corners reach this far
    height, width = rgb.shape[:2]
    left, top = max(int(x) - reach, 0), max(int(y) - reach, 0)
    local = rgb[top:min(int(y) + reach + 1, height), left:min(int(x) + reach + 1, width)]
    centre = torch.tensor([[x - left, y - top]], dtype=torch.float32).expand(len(betas), 2)
    windows = rotated_windows(frame_to_tensor(local), centre, betas)
    if model.features[0].weight.is_contiguous(memory_format=torch.channels_last):
        windows = windows.contiguous(memory_format=torch.channels_last)
    with torch.inference_mode():
        out = model(windows)[:, :, 0, 0]
    phi = decode_angle(out[:, 1], out[:, 2])
    usable = (phi.abs() < PHI_LIMIT - 0.1) & (out[:, 0] >= min_quality)
    return [wrap_angle(float(b - f)) for b, f, ok in zip(betas, phi, usable, strict=True) if ok]


def turn_candidates(model: GraspNet, rgb: np.ndarray, x: float, y: float, min_quality: float = 0.3,
                    steps: int = TURN_SEARCH_STEPS) -> list[float]:
    """End-effector turns about the approach axis (rad, in (-pi, pi]) that would bring the object
    whose window is centred at ``(x, y)`` to its demonstrated orientation, most certain first.

    The network reads angles only within +-45 deg (beyond, its reading saturates, and half a turn
    from the demonstration it is ambiguous), so the window is turned in software by ``beta`` all
    the way round, as the training samples were: turned by ``beta``, an object turned by ``a``
    reads ``a + beta`` wherever that is within range, and every such reading says the object needs
    the turn ``beta - reading = -a``. Those estimates agree in clusters: one for an object without
    symmetry, two or four for a model trained for a symmetric one; each cluster's mean is a
    candidate (readings where the reading falls, at the ambiguous half turn, scatter and form
    none)."""
    betas = torch.arange(steps, dtype=torch.float32) * (2 * math.pi / steps) - math.pi
    clusters = cluster_turns(turn_estimates(model, rgb, x, y, betas, min_quality))
    return [circular_mean(c) for c in clusters if len(c) >= 3]


def near_any(point: tuple[float, float], others: Sequence[tuple[float, float]], radius: float) -> bool:
    return any(math.hypot(point[0] - x, point[1] - y) < radius for x, y in others)


def find_object(model: GraspNet, rgb: np.ndarray, q_map: np.ndarray, min_quality: float = 0.3,
                max_peaks: int = 4, avoid: Sequence[tuple[float, float]] = (),
                avoid_radius: float = 48.0, oriented: bool = True) -> tuple[float, float, list[float]] | None:
    """Where the demonstrated object is in a frame that may show others like it: of the heat
    map's peaks (cells at least as high as their eight neighbours, Q >= ``min_quality``, highest
    first), the one whose window, turned all the way round, reads a consistent turn
    (:func:`turn_candidates`; a look-alike's readings scatter), else the highest. Peaks within
    ``avoid_radius`` px of a point of ``avoid`` (places already refused) are passed over. Returns
    its position (x, y) and turn candidates, or ``None`` if nothing else in view scores
    ``min_quality``. A model of a round object (``oriented`` false) reads no turn: the highest
    peak, with no candidates."""
    padded = np.pad(q_map, 1, constant_values=-np.inf)
    neighbours = np.stack([padded[1 + dr:padded.shape[0] - 1 + dr, 1 + dc:padded.shape[1] - 1 + dc]
                           for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc])
    peaks = np.argwhere((q_map >= neighbours.max(0)) & (q_map >= min_quality))
    if not len(peaks):
        return None
    peaks = [(row, col) for row, col in peaks.tolist()
             if not near_any(cell_to_pixel(row, col), avoid, avoid_radius)]
    if not peaks:
        return None
    peaks = sorted(peaks, key=lambda rc: -q_map[rc[0], rc[1]])[:max_peaks]
    if not oriented:
        return (*cell_to_pixel(*plateau_centre(q_map, *peaks[0])), [])
    found = []
    for row, col in peaks:
        x, y = cell_to_pixel(*plateau_centre(q_map, row, col))
        candidates = turn_candidates(model, rgb, x, y, min_quality)
        found.append((bool(candidates), x, y, candidates))
        if candidates and q_map[row, col] >= q_map[peaks[0][0], peaks[0][1]] - 1e-3:
            break  # the highest peak reads consistently: no need to look further
    consistent = [f for f in found if f[0]]
    _, x, y, candidates = (consistent or found)[0]
    return x, y, candidates


def fine_turn(model: GraspNet, rgb: np.ndarray, x: float, y: float, expected: float,
              min_quality: float = 0.3) -> float | None:
    """The turn the object needs, measured near the ``expected`` one (rad): the mean of the
    estimates from nine turns of the window within 40 deg of it, a steadier figure than one
    reading of the network; ``None`` if no estimate is within range."""
    betas = expected + torch.linspace(-math.radians(40), math.radians(40), 9)
    estimates = turn_estimates(model, rgb, x, y, betas, min_quality)
    near = [e for e in estimates if abs(wrap_angle(e - expected)) < PHI_LIMIT + 0.2]
    return circular_mean(near) if near else None


def cluster_turns(estimates: Sequence[float], tolerance: float = 0.25) -> list[list[float]]:
    """Estimates grouped where they agree within ``tolerance`` (rad, circularly), largest first."""
    clusters: list[list[float]] = []
    for estimate in sorted(estimates):
        for cluster in clusters:
            if abs(wrap_angle(estimate - circular_mean(cluster))) < tolerance:
                cluster.append(estimate)
                break
        else:
            clusters.append([estimate])
    # the first and last of the sorted estimates may belong together across +-pi
    if (len(clusters) > 1
            and abs(wrap_angle(circular_mean(clusters[0]) - circular_mean(clusters[-1]))) < tolerance):
        clusters[0] += clusters.pop()
    return sorted(clusters, key=len, reverse=True)


def circular_mean(angles: Sequence[float]) -> float:
    return math.atan2(sum(math.sin(a) for a in angles), sum(math.cos(a) for a in angles))


class TurnPlan(NamedTuple):
    """How the servo turns the end effector: by ``turn`` from the orientation it started servoing
    in, then on the network's reading of the plain or ``mirrored`` frame."""

    turn: float
    mirrored: bool


def plan_turn(candidates: Sequence[float], wrist: float, turned: float, margin: float,
              mirror_penalty: float = 0.5) -> TurnPlan | None:
    """The turn to make among the candidates (turns from the current orientation), each also the
    full turn the other way round, and each plus half a turn on the mirrored reading (a parallel
    gripper grasps an object turned by ``t`` as one turned by ``t - 180 deg``, which the mirrored
    frame shows as demonstrated): the smallest the wrist (joint 7 at ``wrist``, turning with the
    end effector) has room for, a mirrored one only if it saves more than ``mirror_penalty``.
    ``turned``: how far the end effector has turned since the servo began (the plan's origin)."""
    options = []
    for candidate in candidates:
        for extra, mirrored in ((0.0, False), (math.pi, True)):
            base = wrap_angle(candidate + extra)
            for turn in (base, base - 2 * math.pi, base + 2 * math.pi):
                if abs(wrist + turn) <= WRIST_LIMIT - margin:
                    options.append((abs(turn) + (mirror_penalty if mirrored else 0.0), turn, mirrored))
    if not options:
        return None
    _, turn, mirrored = min(options)
    return TurnPlan(turned + turn, mirrored)
