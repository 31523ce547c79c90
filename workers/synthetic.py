"""Synthetic wrist-camera frames for tests and benchmarks: a textured table with a few distractors
and one distinctive object (a rectangle with a stripe near one end, so its orientation is defined
over the full circle), placed and turned at will. Pure numpy / OpenCV, deterministic per seed.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import cv2
import numpy as np

OBJECT_SIZE = (72, 28)                 # length, width in pixels
OBJECT_COLOUR = (200, 40, 40)
STRIPE_COLOUR = (250, 220, 40)


def _texture(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    coarse = rng.uniform(0, 1, (height // 40 + 2, width // 40 + 2, 3)).astype(np.float32)
    base = cv2.resize(coarse, (width, height), interpolation=cv2.INTER_CUBIC)
    tint = np.array([150, 130, 105], np.float32)
    image = tint + 35 * (base - 0.5) + rng.normal(0, 6, (height, width, 3)).astype(np.float32)
    return np.clip(image, 0, 255).astype(np.uint8)


class Distractor(NamedTuple):
    shape: str                 # "circle" (size: radius) or "box" (size: width, height, turn in deg)
    x: float
    y: float
    reach: float               # radius of a circle around it
    colour: tuple[int, int, int]
    size: tuple[float, ...]


def distractors(seed: int = 0, height: int = 480, width: int = 640) -> list[Distractor]:
    """The table's distractors, all away from the centre, where the demonstrated object is; the
    first in the object's colour but of another shape."""
    rng = np.random.default_rng(seed)
    _texture(rng, height, width)  # the same stream as the table's, which draws its texture first
    cx, cy = width / 2, height / 2
    result = []
    for i in range(6):
        while True:
            x, y = rng.uniform(40, width - 40), rng.uniform(40, height - 40)
            if abs(x - cx) > 110 or abs(y - cy) > 110:
                break
        colour = OBJECT_COLOUR if i == 0 else tuple(int(v) for v in rng.integers(30, 230, 3))
        if i % 2 == 0:
            r = rng.uniform(14, 24)
            result.append(Distractor("circle", x, y, r, colour, (r,)))
        else:
            w, h, turn = rng.uniform(20, 50), rng.uniform(12, 30), rng.uniform(0, 180)
            result.append(Distractor("box", x, y, math.hypot(w, h) / 2, colour, (w, h, turn)))
    return result


def table(seed: int = 0, height: int = 480, width: int = 640) -> np.ndarray:
    """A table top: low-frequency colour noise, fine grain, and the :func:`distractors`."""
    frame = _texture(np.random.default_rng(seed), height, width)
    for d in distractors(seed, height, width):
        if d.shape == "circle":
            cv2.circle(frame, (int(d.x), int(d.y)), int(d.size[0]), d.colour, -1, cv2.LINE_AA)
        else:
            box = cv2.boxPoints(((d.x, d.y), d.size[:2], d.size[2]))
            cv2.fillPoly(frame, [np.round(box).astype(np.int32)], d.colour, cv2.LINE_AA)
    return frame


def clear_spot(x: float, y: float, seed: int = 0, height: int = 480, width: int = 640,
               margin: float = 8.0) -> bool:
    """Whether the object placed at (x, y), in any orientation, stays clear of the distractors
    (the paper asks the operator for the same: objects must not touch)."""
    reach = math.hypot(*OBJECT_SIZE) / 2 + margin
    return all(math.hypot(x - d.x, y - d.y) > reach + d.reach for d in distractors(seed, height, width))


def _corners(x: float, y: float, angle: float, length: float, width: float, offset: float = 0.0):
    """Corners of a rectangle of ``length`` x ``width`` whose centre is ``offset`` along its long
    axis from (x, y), turned counter-clockwise on screen (y down) by ``angle``."""
    ux, uy = math.cos(angle), -math.sin(angle)      # long axis
    vx, vy = -uy, ux                                  # short axis
    cx, cy = x + offset * ux, y + offset * uy
    pts = [(cx + a * length / 2 * ux + b * width / 2 * vx, cy + a * length / 2 * uy + b * width / 2 * vy)
           for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    return np.round(np.array(pts) * 16).astype(np.int32)  # 4 fractional bits for cv2


def draw_object(frame: np.ndarray, x: float, y: float, angle: float) -> tuple[np.ndarray, np.ndarray]:
    """A copy of ``frame`` with the object centred at pixel (x, y), turned by ``angle`` (rad,
    counter-clockwise on screen), and the object's boolean mask."""
    length, width = OBJECT_SIZE
    out = frame.copy()
    mask = np.zeros(frame.shape[:2], np.uint8)
    body = _corners(x, y, angle, length, width)
    stripe = _corners(x, y, angle, length * 0.22, width, offset=length * 0.28)
    cv2.fillPoly(out, [body], OBJECT_COLOUR, cv2.LINE_AA, shift=4)
    cv2.fillPoly(out, [stripe], STRIPE_COLOUR, cv2.LINE_AA, shift=4)
    cv2.fillPoly(mask, [body], 1, cv2.LINE_8, shift=4)
    return out, mask.astype(bool)


def hover_frame(x: float | None = None, y: float | None = None, angle: float = 0.0, seed: int = 0,
                height: int = 480, width: int = 640) -> tuple[np.ndarray, np.ndarray]:
    """A frame of table ``seed`` with the object at (x, y) (default: the frame centre, as in a
    demonstration's hover frame) turned by ``angle``; returns (RGB uint8 frame, object mask)."""
    x = (width - 1) / 2 if x is None else x
    y = (height - 1) / 2 if y is None else y
    return draw_object(table(seed, height, width), x, y, angle)
