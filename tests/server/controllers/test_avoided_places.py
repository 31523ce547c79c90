"""Places the Smart grasp controller refused (the hand would come down on something taller than
the demonstrated grasp allows) are passed over when it looks for the object again."""

from __future__ import annotations

import numpy as np
import torch

from server.controllers.grasp_perception import find_object
from workers.graspnet import GraspNet, cell_to_pixel

FRAME = np.full((480, 640, 3), 128, np.uint8)


def q_map_with(peaks: dict[tuple[int, int], float]) -> np.ndarray:
    q = np.zeros((23, 33), np.float32)
    for cell, value in peaks.items():
        q[cell] = value
    return q


def model() -> GraspNet:
    torch.manual_seed(0)
    return GraspNet().eval()


def test_the_best_peak_at_a_refused_place_gives_way_to_the_next():
    q = q_map_with({(5, 8): 0.95, (15, 25): 0.6})
    refused = cell_to_pixel(5, 8)
    x, y, _ = find_object(model(), FRAME, q, avoid=[(refused[0] + 10, refused[1] - 5)], avoid_radius=48)
    assert (x, y) == cell_to_pixel(15, 25)
    # without it, the best peak wins
    x, y, _ = find_object(model(), FRAME, q)
    assert (x, y) == refused


def test_nothing_but_refused_places_in_view_finds_nothing():
    q = q_map_with({(5, 8): 0.95})
    assert find_object(model(), FRAME, q, avoid=[cell_to_pixel(5, 8)], avoid_radius=48) is None
    # a refused place farther than the radius does not hide it
    far = cell_to_pixel(5, 8)
    assert find_object(model(), FRAME, q, avoid=[(far[0] + 60, far[1])], avoid_radius=48) is not None
