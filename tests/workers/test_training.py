import math

import numpy as np
import pytest
import torch

from workers import synthetic
from workers.graspnet import GraspNet, model_from_bytes, model_to_bytes
from workers.training import Checkpoint, TrainingConfig, train

# Short runs: small batches, a small held-out set.
SHORT = dict(batch_size=16, eval_samples=64, checkpoint_every=5, hard_negative_every=5)


def test_defaults_are_the_papers():
    config = TrainingConfig()
    assert (config.iterations, config.batch_size, config.lr, config.optimizer, config.loss) == \
        (1000, 128, 0.001, "adam", "mse")
    assert config.channels == (8, 8, 16, 16) and config.checkpoint_every == 100


def test_a_config_dict_is_validated_into_a_config():
    config = TrainingConfig.model_validate({"iterations": 50, "channels": [4, 4, 8, 8],
                                            "samples": {"max_rotation": 1.0}})
    assert config.iterations == 50 and config.channels == (4, 4, 8, 8)
    assert config.samples.max_rotation == 1.0


@pytest.mark.parametrize("field, value", [
    ("iterations", 0), ("iterations", 100_001), ("iterations", "many"), ("iterations", 2.5),
    ("batch_size", 0), ("batch_size", 2048), ("lr", 0.0), ("lr", 1.5), ("lr", float("nan")),
    ("optimizer", "rmsprop"), ("loss", "hinge"), ("channels", [8, 8, 16]), ("channels", [8, 0, 16, 16]),
    ("fc_width", 0), ("checkpoint_every", 0), ("seed", -1), ("threads", 0), ("eval_samples", 1),
    ("no_such_setting", 1),
])
def test_nonsense_is_a_value_error_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        TrainingConfig.model_validate({field: value})


def test_nonsense_in_the_sample_settings_names_the_nested_field():
    with pytest.raises(ValueError, match="samples.positive_fraction"):
        TrainingConfig.model_validate({"samples": {"positive_fraction": 0}})
    with pytest.raises(ValueError, match="context_radius"):
        TrainingConfig.model_validate({"samples": {"context_radius": [50, 20]}})


def test_train_accepts_a_dict_and_refuses_nonsense_before_working(hover):
    frame, _ = hover
    with pytest.raises(ValueError, match="batch_size"):
        train([frame], {"batch_size": -3})


def test_a_short_run_reports_progress_checkpoints_and_metrics(hover):
    frame, _ = hover
    progress, checkpoints = [], []
    result = train([frame], TrainingConfig(iterations=12, **SHORT),
                   on_progress=lambda it, loss: progress.append((it, loss)),
                   on_checkpoint=checkpoints.append)
    assert [it for it, _ in progress] == list(range(1, 13))
    assert result.loss_curve == [loss for _, loss in progress] and result.first_iteration == 1
    assert all(math.isfinite(loss) for loss in result.loss_curve)
    assert [c.iteration for c in checkpoints] == [5, 10, 12]   # every 5 and the last
    assert checkpoints[-1].state_dict == result.state_dict
    assert len(checkpoints[1].loss_curve) == 10
    model = model_from_bytes(checkpoints[0].state_dict)
    assert model(torch.rand(1, 3, 128, 128)).shape == (1, 3, 1, 1)
    assert set(result.metrics) >= {"q_accuracy", "angle_error_rad", "loss"}
    assert 0 <= result.metrics["q_accuracy"] <= 1
    assert result.metrics["samples"] == 64
    timings = result.timings
    assert timings["total_s"] >= timings["data_s"] + timings["step_s"] > 0
    assert timings["samples_per_s"] == pytest.approx(12 * 16 / timings["total_s"])
    assert result.config["iterations"] == 12 and not result.stopped


def test_training_lowers_the_loss(hover):
    frame, _ = hover
    result = train([frame], TrainingConfig(iterations=60, batch_size=32, eval_samples=64))
    assert np.mean(result.loss_curve[-10:]) < 0.75 * np.mean(result.loss_curve[:10])


def test_the_same_seed_trains_the_same_weights(hover):
    frame, _ = hover
    a = train([frame], TrainingConfig(iterations=6, seed=4, **SHORT))
    b = train([frame], TrainingConfig(iterations=6, seed=4, **SHORT))
    c = train([frame], TrainingConfig(iterations=6, seed=5, **SHORT))
    assert a.loss_curve == b.loss_curve and a.loss_curve != c.loss_curve


def test_resuming_from_a_checkpoint_continues_the_run_where_it_was(hover):
    frame, _ = hover
    config = TrainingConfig(iterations=10, **SHORT)
    checkpoints = []
    whole = train([frame], config, on_checkpoint=checkpoints.append)
    middle = checkpoints[0]
    assert middle.iteration == 5
    progress = []
    resumed = train([frame], config, resume_from=middle, on_progress=lambda it, loss: progress.append(it))
    assert progress == [6, 7, 8, 9, 10]                    # the iteration count goes on
    assert resumed.iteration == 10 and resumed.first_iteration == 1
    assert resumed.loss_curve[:5] == whole.loss_curve[:5]  # the curve goes on, too
    # same batches, same optimizer state: the same run as without the interruption
    np.testing.assert_allclose(resumed.loss_curve, whole.loss_curve, rtol=1e-4)
    a, b = model_from_bytes(resumed.state_dict), model_from_bytes(whole.state_dict)
    for p, q in zip(a.parameters(), b.parameters(), strict=True):
        torch.testing.assert_close(p, q, atol=1e-5, rtol=1e-4)


def test_resuming_from_a_plain_tuple_without_the_curve(hover):
    frame, _ = hover
    config = TrainingConfig(iterations=8, **SHORT)
    checkpoints = []
    train([frame], config, on_checkpoint=checkpoints.append)
    iteration, weights, optimizer_state, _ = checkpoints[0]
    resumed = train([frame], config, resume_from=(iteration, weights, optimizer_state))
    assert resumed.first_iteration == 6 and len(resumed.loss_curve) == 3 and resumed.iteration == 8


def test_resuming_without_optimizer_state_would_differ(hover):
    # the optimizer state matters: Adam's moments change the next steps
    frame, _ = hover
    config = TrainingConfig(iterations=8, **SHORT)
    checkpoints = []
    whole = train([frame], config, on_checkpoint=checkpoints.append)
    middle = checkpoints[0]
    fresh_optimizer = torch.optim.Adam(GraspNet().parameters(), lr=config.lr)
    import io
    buffer = io.BytesIO()
    torch.save(fresh_optimizer.state_dict(), buffer)
    reset = train([frame], config, resume_from=Checkpoint(middle.iteration, middle.state_dict,
                                                          buffer.getvalue(), middle.loss_curve))
    assert reset.loss_curve[5:] != whole.loss_curve[5:]


def test_a_checkpoint_of_another_network_is_refused(hover):
    frame, _ = hover
    other = model_to_bytes(GraspNet((4, 4, 8, 8)))
    with pytest.raises(ValueError, match="does not fit"):
        train([frame], TrainingConfig(iterations=5, **SHORT), resume_from=(2, other, b"", ()))
    with pytest.raises(ValueError, match="iteration"):
        train([frame], TrainingConfig(iterations=5, **SHORT), resume_from=(9, other, b""))


def test_should_stop_ends_the_run_early(hover):
    frame, _ = hover
    progress = []
    result = train([frame], TrainingConfig(iterations=100, **SHORT),
                   on_progress=lambda it, loss: progress.append(it), should_stop=lambda: len(progress) >= 3)
    assert result.stopped and result.iteration == 3 and progress == [1, 2, 3]
    assert result.metrics == {}
    assert model_from_bytes(result.state_dict) is not None


def test_threads_are_set_for_the_run_and_restored(hover):
    frame, _ = hover
    before = torch.get_num_threads()
    seen = []
    train([frame], TrainingConfig(iterations=2, threads=1, **SHORT),
          on_progress=lambda it, loss: seen.append(torch.get_num_threads()))
    assert seen == [1, 1] and torch.get_num_threads() == before


@pytest.mark.parametrize("optimizer, loss", [("sgd", "mse"), ("adam", "l1"), ("adam", "smooth_l1")])
def test_other_optimizers_and_losses_run(hover, optimizer, loss):
    frame, _ = hover
    result = train([frame], TrainingConfig(iterations=3, optimizer=optimizer, loss=loss, **SHORT))
    assert len(result.loss_curve) == 3 and all(math.isfinite(v) for v in result.loss_curve)


def test_other_demonstrations_and_extra_examples_are_used(hover):
    frame, _ = hover
    extra, _ = synthetic.hover_frame(seed=3, angle=0.4)
    other, _ = synthetic.hover_frame(seed=5)
    result = train([frame, extra], TrainingConfig(iterations=3, **SHORT), negatives_from=[other])
    assert result.iteration == 3 and "q_accuracy" in result.metrics


def test_denormals_are_flushed_while_training_only(hover):
    # they slow a run down several times over as the loss falls
    frame, _ = hover
    tiny = torch.tensor([1e-39])
    seen = []
    train([frame], TrainingConfig(iterations=2, **SHORT),
          on_progress=lambda it, loss: seen.append(float(tiny * 1.0)))
    assert seen == [0.0, 0.0]
    assert float(tiny * 1.0) > 0
