"""What the smart grasp controller relies on, from one model trained on one synthetic hover frame
with the default config (1000 iterations x 128; 300 iterations were not always enough to put the
object above the look-alike red disc on the table). About a minute on two idle cores."""

import math

import numpy as np
import pytest

from workers import synthetic
from workers.graspnet import best_grasp, decode_angle, heat_map, model_from_bytes, pixel_to_cell, predict
from workers.training import TrainingConfig, train

# The fixture trains for about a minute on two idle cores, several minutes on loaded shared ones.
pytestmark = [pytest.mark.slow, pytest.mark.timeout(1200)]

# (x, y, angle): the object moved anywhere in view and turned by up to +-160 deg
PLACEMENTS = [(150, 120, 0.5), (500, 350, -2.0), (450, 150, 2.5), (200, 380, 1.0), (390, 300, -0.3),
              (110, 300, 2.8)]


@pytest.fixture(scope="module")
def trained(hover):
    frame, _ = hover
    result = train([frame], TrainingConfig())
    return result, model_from_bytes(result.state_dict).eval()


@pytest.mark.parametrize("x, y, angle", PLACEMENTS)
def test_the_heat_map_peaks_within_two_cells_of_the_moved_object(trained, x, y, angle):
    _, model = trained
    frame, _ = synthetic.hover_frame(x, y, angle)
    best = best_grasp(*heat_map(model, frame))
    row, col = pixel_to_cell(x, y)
    assert max(abs(best.row - row), abs(best.col - col)) <= 2, (best, (row, col))
    assert best.q > 0.5


def test_the_placements_leave_the_object_clear_of_the_distractors():
    assert all(synthetic.clear_spot(x, y) for x, y, _ in PLACEMENTS)


def test_an_empty_table_scores_low_everywhere(trained):
    _, model = trained
    q_map, _ = heat_map(model, synthetic.table(seed=0))
    assert q_map.max() < 0.5


def test_the_angle_error_on_rotated_positives_is_below_0_15_rad(trained):
    result, _ = trained
    assert result.metrics["angle_error_rad"] < 0.15
    assert result.metrics["q_accuracy"] > 0.95


@pytest.mark.parametrize("angle", [-0.5, -0.2, 0.2, 0.5])
def test_the_angle_of_the_object_turned_in_place(trained, angle):
    # drawn turned (not a rotated copy of the hover frame): the table around it stays put
    _, model = trained
    frame, _ = synthetic.hover_frame(angle=angle)
    out = predict(model, frame)
    assert float(decode_angle(out[1, 11, 16], out[2, 11, 16])) == pytest.approx(angle, abs=0.2)


def test_the_loss_fell(trained):
    result, _ = trained
    assert np.mean(result.loss_curve[-20:]) < 0.3 * np.mean(result.loss_curve[:20])
    assert result.iteration == 1000 and math.isfinite(result.loss_curve[-1])
