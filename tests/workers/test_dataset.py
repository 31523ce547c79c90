import math

import cv2
import numpy as np
import pytest
import torch
from torch.nn import functional as F

from workers import synthetic
from workers.dataset import (
    KIND_HARD_NEGATIVE,
    KIND_NEGATIVE,
    KIND_OTHER_DEMO,
    KIND_POSITIVE,
    SampleConfig,
    SampleGenerator,
    _affine_grid,
    angle_label,
    preview_grid,
)
from workers.graspnet import CROP, PHI_LIMIT

STILL = dict(positive_shift=0.0, context_swap_fraction=0.0)  # crops exactly as cut


def g(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def as_uint8(image: torch.Tensor) -> np.ndarray:
    return (image.permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)


def mask_frame(mask: np.ndarray) -> np.ndarray:
    return np.repeat(mask[:, :, None].astype(np.uint8) * 255, 3, axis=2)


def test_a_positive_is_the_centre_crop_rotated_as_opencv_rotates(hover):
    frame, _ = hover
    samples = SampleGenerator([frame], config=SampleConfig(**STILL)).generate(6, g(), n_positive=6,
                                                                              jitter=False)
    centre = ((frame.shape[1] - 1) / 2, (frame.shape[0] - 1) / 2)
    for image, theta in zip(samples.images, samples.rotation.tolist(), strict=True):
        matrix = cv2.getRotationMatrix2D(centre, math.degrees(theta), 1.0)  # positive = counter-clockwise
        matrix[:, 2] -= (centre[0] - (CROP - 1) / 2, centre[1] - (CROP - 1) / 2)
        expected = cv2.warpAffine(frame, matrix, (CROP, CROP), flags=cv2.INTER_LINEAR).astype(np.float32)
        diff = np.abs(as_uint8(image).astype(np.float32) - expected)[8:-8, 8:-8]
        assert diff.mean() < 1.0, f"rotation {theta:.2f}: mean difference {diff.mean():.2f}"


def test_a_positive_label_is_the_rotation_applied_within_the_clamp(hover):
    frame, _ = hover
    samples = SampleGenerator([frame]).generate(400, g(1), n_positive=400, jitter=False)
    theta, label = samples.rotation, samples.angle
    assert samples.quality.eq(1).all() and samples.positive.all()
    assert theta.abs().max() > 2.5                      # default: the whole circle
    inside = theta.abs() <= PHI_LIMIT
    torch.testing.assert_close(label[inside], theta[inside])
    torch.testing.assert_close(label[~inside], PHI_LIMIT * torch.sign(theta[~inside]))


def test_a_rotated_object_looks_turned_by_its_label(hover):
    frame, _ = hover
    # the object's long axis (of its mask) turns with the positive's rotation
    _, mask = hover
    samples = SampleGenerator([mask_frame(mask)], config=SampleConfig(max_rotation=PHI_LIMIT, **STILL)) \
        .generate(8, g(2), n_positive=8, jitter=False)
    for image, label in zip(samples.images, samples.angle.tolist(), strict=True):
        ys, xs = np.nonzero(image[0].numpy() > 0.5)
        cov = np.cov(np.stack([xs, -ys]))                # y up, so counter-clockwise is positive
        eigenvalues, vectors = np.linalg.eigh(cov)
        axis = vectors[:, 1]
        measured = math.atan2(axis[1], axis[0])
        measured = (measured + math.pi / 2) % math.pi - math.pi / 2   # an axis, not a direction
        assert measured == pytest.approx(label, abs=0.05)


def test_symmetric_gripper_wraps_half_turns():
    theta = torch.tensor([0.1, 3.0, -3.0, 1.2, math.pi / 2 + 0.2])
    torch.testing.assert_close(angle_label(theta),
                               torch.tensor([0.1, PHI_LIMIT, -PHI_LIMIT, PHI_LIMIT, PHI_LIMIT]))
    torch.testing.assert_close(angle_label(theta, symmetric_gripper=True),
                               torch.tensor([0.1, 3.0 - math.pi, math.pi - 3.0, PHI_LIMIT, -PHI_LIMIT]))


def test_max_rotation_limits_the_positives_rotation(hover):
    frame, _ = hover
    samples = SampleGenerator([frame], config=SampleConfig(max_rotation=0.3)).generate(200, g(),
                                                                                       n_positive=200)
    assert samples.rotation.abs().max() <= 0.3


def object_pixels(images: torch.Tensor) -> torch.Tensor:
    return (images[:, 0] > 0.5).flatten(1).sum(1).float()


def test_negatives_do_not_contain_the_centre_object(hover):
    _, mask = hover
    generator = SampleGenerator([mask_frame(mask)], config=SampleConfig(context_swap_fraction=0.0))
    samples = generator.generate(1000, g(3), n_positive=200, jitter=False)
    pixels = object_pixels(samples.images)
    positive, negative = samples.kind == KIND_POSITIVE, samples.kind == KIND_NEGATIVE
    # a negative's centre is at least two map cells (32 px) off the object's centre ...
    offset = (samples.centre[negative] - torch.tensor([319.5, 239.5])).abs()
    assert (offset.max(1).values >= 32).all()
    # ... most show none of it, and on average they show very little
    assert (pixels[negative] == 0).float().mean() > 0.8
    assert pixels[negative].mean() < 0.1 * pixels[positive].mean()
    assert pixels[positive].min() > 0.9 * mask.sum()


def test_far_negatives_show_nothing_of_the_object_in_their_middle(hover):
    _, mask = hover
    config = SampleConfig(negative_min_offset=64)
    samples = SampleGenerator([mask_frame(mask)], config=config).generate(500, g(3), n_positive=1,
                                                                          jitter=False)
    negatives = samples.images[samples.kind == KIND_NEGATIVE][:, 0]
    yy, xx = torch.meshgrid(torch.arange(CROP), torch.arange(CROP), indexing="ij")
    middle = ((yy - 63.5) ** 2 + (xx - 63.5) ** 2) < 20 ** 2   # 64 px away minus the object's 39 px
    assert (negatives[:, middle] < 0.5).all()


def test_negatives_cover_the_rest_of_the_frame(hover):
    frame, _ = hover
    samples = SampleGenerator([frame]).generate(2000, g(4), n_positive=1)
    centre = samples.centre[samples.kind == KIND_NEGATIVE]
    assert centre[:, 0].min() < 80 and centre[:, 0].max() > 560
    assert centre[:, 1].min() < 80 and centre[:, 1].max() > 400


def test_jitter_changes_pixels_but_not_labels(hover):
    frame, _ = hover
    generator = SampleGenerator([frame])
    plain = generator.generate(64, g(5), jitter=False)
    jittered = generator.generate(64, g(5), jitter=True)
    for name in ("quality", "angle", "rotation", "centre", "kind"):
        torch.testing.assert_close(getattr(jittered, name), getattr(plain, name))
    change = (jittered.images - plain.images).abs().mean((1, 2, 3))
    assert (change > 0.005).float().mean() > 0.9
    assert jittered.images.min() >= 0 and jittered.images.max() <= 1


def test_zero_jitter_is_the_identity(hover):
    frame, _ = hover
    generator = SampleGenerator([frame], config=SampleConfig(brightness=0, contrast=0, saturation=0))
    images = generator.generate(8, g(6), jitter=False).images
    torch.testing.assert_close(generator.jitter(images.clone(), g(7)), images, atol=1e-6, rtol=0)


def test_saturation_jitter_keeps_the_gray_level(hover):
    frame, _ = hover
    generator = SampleGenerator([frame], config=SampleConfig(brightness=0, contrast=0, saturation=0.9))
    images = generator.generate(16, g(8), jitter=False).images
    jittered = generator.jitter(images.clone(), g(9))
    luma = torch.tensor([0.299, 0.587, 0.114]).view(1, 3, 1, 1)
    unclipped = ((jittered > 0.001) & (jittered < 0.999)).all(1)
    torch.testing.assert_close((jittered * luma).sum(1)[unclipped], (images * luma).sum(1)[unclipped],
                               atol=0.02, rtol=0)
    assert (jittered - images).abs().mean() > 0.005


def test_other_demonstrations_give_centred_negatives():
    hover, _ = synthetic.hover_frame(seed=0)
    other, _ = synthetic.hover_frame(seed=1, angle=1.0)
    generator = SampleGenerator([hover], negatives_from=[other], config=SampleConfig(**STILL))
    samples = generator.generate(128, g(10), jitter=False)
    others = samples.kind == KIND_OTHER_DEMO
    assert others.sum() == 16                           # a quarter of the 64 negatives
    assert (samples.source[others] == 1).all() and (samples.quality[others] == 0).all()
    torch.testing.assert_close(samples.centre[others], torch.tensor([[319.5, 239.5]]).expand(16, 2))
    # the crop really comes from the other frame
    index = int(others.nonzero()[0])
    unrotated = generator.generate(1, g(0), n_positive=1, jitter=False)  # of the hover frame
    assert not torch.allclose(samples.images[index], unrotated.images[0])


def test_extra_examples_are_positives_too():
    first, _ = synthetic.hover_frame(seed=0)
    second, _ = synthetic.hover_frame(seed=2, angle=0.5)
    generator = SampleGenerator([first, second], config=SampleConfig(max_rotation=0.0, **STILL))
    samples = generator.generate(200, g(11), n_positive=100, jitter=False)
    positive = samples.positive
    assert set(samples.source[positive].tolist()) == {0, 1}
    from_second = samples.images[positive & (samples.source == 1)][0]
    expected = second[240 - 64:240 + 64, 320 - 64:320 + 64].astype(np.float32)
    assert np.abs(as_uint8(from_second).astype(np.float32) - expected).mean() < 1.0


def test_the_fast_affine_grid_is_torchs():
    theta = torch.randn(5, 2, 3)
    torch.testing.assert_close(_affine_grid(theta),
                               F.affine_grid(theta, [5, 3, CROP, CROP], align_corners=False),
                               atol=1e-5, rtol=0)


def test_hard_negatives_come_from_the_heat_maps_maxima_outside_the_centre(hover):
    frame, _ = hover
    generator = SampleGenerator([frame], config=SampleConfig(hard_negative_fraction=0.5))
    q_map = np.zeros((23, 33), np.float32)
    q_map[3, 29] = 1.0                                    # a false maximum: pixel (527.5, 111.5)
    q_map[11, 16] = 1.0                                   # the object itself: never a negative
    generator.update_hard_negatives([q_map])
    samples = generator.generate(400, g(13), n_positive=200)
    hard = samples.kind == KIND_HARD_NEGATIVE
    assert int(hard.sum()) == 100 and (samples.quality[hard] == 0).all()
    near = ((samples.centre[hard] - torch.tensor([527.5, 111.5])).abs() <= 8).all(1)
    assert 0.8 < near.float().mean() < 0.97                # a tenth is spread over the frame
    offset = (samples.centre[hard] - torch.tensor([319.5, 239.5])).abs().max(1).values
    assert (offset >= 32).all()
    with pytest.raises(ValueError, match="q_maps"):
        generator.update_hard_negatives([np.zeros((5, 5))])


def test_context_swap_keeps_the_middle_and_replaces_the_surroundings(hover):
    frame, _ = hover
    config = dict(positive_shift=0.0, max_rotation=0.0, context_radius=(40.0, 40.0))
    plain = SampleGenerator([frame], config=SampleConfig(context_swap_fraction=0.0, **config))
    swapping = SampleGenerator([frame], config=SampleConfig(context_swap_fraction=1.0, **config))
    a = plain.generate(16, g(14), n_positive=16, jitter=False)
    b = swapping.generate(16, g(14), n_positive=16, jitter=False)
    assert b.swapped.all() and not a.swapped.any()
    torch.testing.assert_close(b.angle, a.angle)
    yy, xx = torch.meshgrid(torch.arange(CROP), torch.arange(CROP), indexing="ij")
    r = torch.hypot(yy - 63.5, xx - 63.5)
    inner, outer = r < 34, r > 46
    diff = (a.images - b.images).abs().mean(1)
    assert diff[:, inner].max() < 1e-5                    # the object's disc is untouched
    assert (diff[:, outer].mean(1) > 0.02).all()          # the surroundings come from elsewhere
    half = SampleGenerator([frame], config=SampleConfig(context_swap_fraction=0.5)).generate(400, g(15))
    assert 0.4 < half.swapped.float().mean() < 0.6


def test_every_batch_is_fresh(hover):
    frame, _ = hover
    generator, rng = SampleGenerator([frame]), g(12)
    a, b = generator.generate(16, rng), generator.generate(16, rng)
    assert not torch.allclose(a.rotation, b.rotation)
    assert (a.images - b.images).abs().mean() > 0.01


def test_batch_composition_follows_the_config(hover):
    frame, _ = hover
    samples = SampleGenerator([frame], config=SampleConfig(positive_fraction=0.25)).generate(128, g())
    assert int(samples.positive.sum()) == 32 and samples.images.shape == (128, 3, CROP, CROP)
    assert samples.images.dtype == torch.float32


def test_preview_grid_tiles_positives_above_negatives(hover):
    frame, _ = hover
    image = preview_grid(SampleGenerator([frame]), n=8)
    tile = CROP + 6
    assert image.dtype == np.uint8 and image.shape == (2 * tile + 6, 8 * tile, 3)
    assert tuple(image[1, 1]) == (40, 200, 40)            # green border: a positive
    assert tuple(image[tile + 6 + 1, 1]) == (220, 40, 40)  # red border: a negative
    big = preview_grid(SampleGenerator([frame]), n=12, columns=6)
    assert big.shape == (4 * tile + 6, 6 * tile, 3)


def test_frames_that_cannot_give_samples_are_refused(hover):
    frame, _ = hover
    with pytest.raises(ValueError, match="at least one hover frame"):
        SampleGenerator([])
    with pytest.raises(ValueError, match="hover_frames\\[0\\]"):
        SampleGenerator([frame.astype(np.float32)])
    with pytest.raises(ValueError, match="negatives_from\\[0\\]"):
        SampleGenerator([frame], negatives_from=[frame[:100]])
    with pytest.raises(ValueError, match="no room for negatives"):
        SampleGenerator([frame[:160, :160]])
    with pytest.raises(ValueError):
        SampleConfig(positive_fraction=1.5)


def test_the_synthetic_table_keeps_its_distractors_away_from_the_object():
    table = synthetic.table(seed=0)
    frame, mask = synthetic.hover_frame(seed=0)
    around = cv2.dilate(mask.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)  # antialiasing
    assert (frame[~around] == table[~around]).all() and mask.sum() > 1500
    assert not synthetic.clear_spot(*[(d.x, d.y) for d in synthetic.distractors(0)][0])
    assert synthetic.clear_spot(319.5, 239.5)


def test_object_symmetry_is_measured_on_the_hover_frame(hover):
    from workers.dataset import object_symmetry, rotation_similarity

    frame, _ = hover
    assert object_symmetry(frame) == 1  # the synthetic object has a stripe at one end
    # a plain table with sensor noise, as in the simulator's wrist camera
    table = np.clip(np.random.default_rng(0).normal(150, 4, (480, 640, 3)), 0, 255).astype(np.uint8)
    square, bar = table.copy(), table.copy()
    cv2.rectangle(square, (300, 220), (339, 259), (30, 160, 200), -1)   # looks the same a quarter turn on
    cv2.rectangle(bar, (270, 228), (369, 251), (30, 160, 200), -1)      # and a bar half a turn on
    assert object_symmetry(square) == 4 and object_symmetry(bar) == 2
    ring, can = table.copy(), table.copy()
    cv2.circle(ring, (320, 240), 30, (200, 200, 140), 10)   # a roll of tape: no orientation at all
    cv2.circle(can, (320, 240), 32, (190, 40, 40), -1)
    cv2.circle(can, (320, 240), 24, (160, 160, 165), -1)
    assert object_symmetry(ring) == 0 and object_symmetry(can) == 0
    assert rotation_similarity(square[:130, :130], 90) <= 1.0  # a small frame is measured on a smaller disc


def test_labels_wrap_with_the_object_s_symmetry(hover):
    theta = torch.tensor([0.3, 0.3 + math.pi / 2, 0.3 + math.pi, -0.3 - math.pi])
    torch.testing.assert_close(angle_label(theta, symmetry=4), torch.tensor([0.3, 0.3, 0.3, -0.3]))
    torch.testing.assert_close(angle_label(theta, symmetry=2),
                               torch.tensor([0.3, -math.pi / 4, 0.3, -0.3]))
    torch.testing.assert_close(angle_label(theta, symmetry=0), torch.zeros(4))  # round: nothing to align
    frame, _ = hover
    assert SampleGenerator([frame], config=SampleConfig(symmetry=2)).symmetry == 2
