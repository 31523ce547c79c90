import math

import numpy as np
import pytest
import torch

from workers.graspnet import (
    CROP,
    PHI_LIMIT,
    GraspNet,
    best_grasp,
    cell_to_pixel,
    centre_cell,
    decode_angle,
    encode_angle,
    frame_to_tensor,
    heat_map,
    map_size,
    model_from_bytes,
    model_to_bytes,
    pixel_to_cell,
    predict,
    prepare_for_inference,
)


@pytest.fixture
def model() -> GraspNet:
    torch.manual_seed(0)
    return GraspNet().eval()


def test_a_128_crop_gives_one_cell_of_three_outputs(model):
    with torch.no_grad():
        assert model(torch.rand(5, 3, CROP, CROP)).shape == (5, 3, 1, 1)


def test_a_480x640_frame_gives_3x23x33_in_one_pass(model):
    with torch.no_grad():
        assert model(torch.rand(1, 3, 480, 640)).shape == (1, 3, 23, 33)
    assert map_size(480, 640) == (23, 33)


def test_outputs_are_in_their_activation_ranges(model):
    with torch.no_grad():
        out = model(torch.rand(2, 3, 200, 300) * 4 - 2)  # far outside the usual input range
    q, o1, o2 = out[:, 0], out[:, 1], out[:, 2]
    assert q.min() >= 0 and q.max() <= 1 and o1.min() >= 0 and o1.max() <= 1
    assert o2.min() >= -1 and o2.max() <= 1


def test_layers_are_the_papers(model):
    convs = [m for m in model.features if isinstance(m, torch.nn.Conv2d)]
    assert [c.out_channels for c in convs] == [8, 8, 16, 16]
    assert all(c.kernel_size == (5, 5) and c.stride == (2, 2) for c in convs)
    assert model.fc1.kernel_size == (1, 1) and model.fc2.kernel_size == (1, 1)


def test_each_map_cell_is_the_output_of_its_128_window(model):
    frame = torch.rand(1, 3, 480, 640)
    with torch.no_grad():
        full = model(frame)[0]
        for row, col in [(0, 0), (11, 16), (22, 32), (5, 27)]:
            window = frame[:, :, 16 * row:16 * row + CROP, 16 * col:16 * col + CROP]
            torch.testing.assert_close(model(window)[0, :, 0, 0], full[:, row, col], atol=1e-5, rtol=0)


def test_cell_centres_map_to_frame_pixels():
    assert cell_to_pixel(11, 16) == (319.5, 239.5)          # the frame centre
    assert centre_cell(480, 640) == (11.0, 16.0)
    assert cell_to_pixel(0, 0) == (63.5, 63.5)              # centre of the top-left 128 window
    assert cell_to_pixel(22, 32) == (575.5, 415.5)
    assert pixel_to_cell(*cell_to_pixel(7, 3)) == (7.0, 3.0)


@pytest.mark.parametrize("phi", [-PHI_LIMIT, -0.5, -0.1, 0.0, 0.02, 0.3, PHI_LIMIT])
def test_angle_encode_decode_round_trip(phi):
    o1, o2 = encode_angle(torch.tensor(phi)).tolist()
    assert 0.0 <= o1 <= 1.0 + 1e-7          # cos 2Phi is in the sigmoid's range
    assert decode_angle(o1, o2) == pytest.approx(phi, abs=1e-6)
    assert float(decode_angle(torch.tensor(o1), torch.tensor(o2))) == pytest.approx(phi, abs=1e-6)


def test_angles_beyond_45_degrees_are_clamped():
    o1, o2 = encode_angle(torch.tensor([1.2, -2.0])).unbind(-1)
    torch.testing.assert_close(decode_angle(o1, o2), torch.tensor([PHI_LIMIT, -PHI_LIMIT]))


def test_decode_works_on_arrays():
    phi = np.linspace(-0.7, 0.7, 9)
    assert np.allclose(decode_angle(np.cos(2 * phi), np.sin(2 * phi)), phi)


def test_heat_map_and_best_grasp_on_a_frame(model):
    frame = np.random.default_rng(0).integers(0, 256, (480, 640, 3), dtype=np.uint8)
    q_map, angle_map = heat_map(model, frame)
    assert q_map.shape == angle_map.shape == (23, 33)
    assert np.all(np.abs(angle_map) <= PHI_LIMIT + 1e-6)
    q_map = q_map.copy()
    q_map[4, 29] = 2.0
    best = best_grasp(q_map, angle_map)
    assert (best.row, best.col, best.q) == (4, 29, 2.0)
    assert best.angle == pytest.approx(float(angle_map[4, 29]))
    assert best.pixel == cell_to_pixel(4, 29)
    row, col, q, angle = best                              # a plain tuple too
    assert (row, col) == (4, 29)


def test_channels_last_inference_matches_the_training_layout(model):
    frame = np.random.default_rng(1).integers(0, 256, (480, 640, 3), dtype=np.uint8)
    plain = predict(model, frame)
    fast = predict(prepare_for_inference(model_from_bytes(model_to_bytes(model))), frame)
    torch.testing.assert_close(fast, plain, atol=1e-5, rtol=0)


def test_weights_round_trip_through_bytes():
    torch.manual_seed(3)
    model = GraspNet((4, 6, 8, 10), fc_width=12)
    data = model_to_bytes(prepare_for_inference(model))
    assert isinstance(data, bytes)
    loaded = model_from_bytes(data)
    assert loaded.channels == (4, 6, 8, 10) and loaded.fc_width == 12
    x = torch.rand(1, 3, 128, 160)
    with torch.no_grad():
        torch.testing.assert_close(loaded.eval()(x), model.eval()(x))


def test_bytes_that_are_not_graspnet_weights_are_refused():
    with pytest.raises(ValueError, match="not GraspNet weights"):
        model_from_bytes(model_to_bytes(torch.nn.Linear(2, 2)))


@pytest.mark.parametrize("frame", [np.zeros((480, 640), np.uint8), np.zeros((480, 640, 3), np.float32),
                                   np.zeros((100, 640, 3), np.uint8)])
def test_frames_that_are_not_rgb_uint8_or_too_small_are_refused(frame):
    with pytest.raises(ValueError):
        frame_to_tensor(frame)


def test_bad_network_sizes_are_refused():
    with pytest.raises(ValueError):
        GraspNet((8, 8, 16))
    with pytest.raises(ValueError):
        GraspNet((8, 0, 16, 16))
    assert math.isclose(PHI_LIMIT, math.pi / 4)


def test_the_normalisation_folded_into_the_first_layer_is_exact(model):
    from workers.graspnet import _normalised_conv, normalise

    x = torch.rand(2, 3, 130, 140)
    conv = model.features[0]
    with torch.no_grad():
        torch.testing.assert_close(_normalised_conv(conv, x), conv(normalise(x)), atol=1e-4, rtol=1e-5)
