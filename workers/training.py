"""Training a step's GraspNet (seed 001, sections 4 and 5.3): a plain function that knows nothing
of queues or databases. The caller gets progress, checkpoints and a stop switch through callbacks.

Usage::

    result = train([hover_frame], TrainingConfig(iterations=1000),
                   on_progress=lambda it, loss: ..., on_checkpoint=lambda ckpt: store(ckpt),
                   should_stop=cancel_requested)
    model = model_from_bytes(result.state_dict)

Loss: ``loss(Q, label)`` over every sample plus ``loss((O1, O2), (cos 2Phi, sin 2Phi))`` over the
positives only (a negative's angle means nothing). Mini-batches are fresh for every iteration and
drawn from a generator seeded by ``(seed, iteration)``, so a run resumed from a checkpoint sees
exactly the batches the uninterrupted run would have seen.
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import logging
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, NamedTuple

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field, field_validator
from torch.nn import functional as F

from workers.dataset import SampleConfig, SampleGenerator, Samples
from workers.graspnet import (
    DEFAULT_CHANNELS,
    DEFAULT_FC_WIDTH,
    PHI_LIMIT,
    GraspNet,
    decode_angle,
    encode_angle,
    state_dict_from_bytes,
    state_dict_to_bytes,
)

log = logging.getLogger(__name__)

LOSSES = {"mse": F.mse_loss, "l1": F.l1_loss, "smooth_l1": F.smooth_l1_loss}


class TrainingConfig(BaseModel):
    """Hyper-parameters and network sizes of one training run (defaults: seed 001, section 5.3).
    Invalid values raise ``pydantic.ValidationError``, a ``ValueError`` naming the field."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    iterations: int = Field(1000, ge=1, le=100_000)
    batch_size: int = Field(128, ge=1, le=1024)
    lr: float = Field(0.001, gt=0.0, le=1.0)
    optimizer: Literal["adam", "sgd"] = "adam"
    loss: Literal["mse", "l1", "smooth_l1"] = "mse"
    channels: tuple[int, int, int, int] = DEFAULT_CHANNELS
    fc_width: int = Field(DEFAULT_FC_WIDTH, ge=1, le=1024)
    checkpoint_every: int = Field(100, ge=1, le=100_000)
    seed: int = Field(0, ge=0, le=2**31 - 1)
    threads: int | None = Field(2, ge=1, le=256, description="torch threads while training; "
                                "None leaves the process's setting alone")
    hard_negative_every: int = Field(10, ge=1, le=100_000, description="iterations between "
                                     "refreshes of the hover frames' heat maps that hard negatives "
                                     "are drawn from (samples.hard_negative_fraction)")
    eval_samples: int = Field(512, ge=2, le=8192, description="size of the held-out generated set")
    eval_seed: int = Field(20_240_001, ge=0, le=2**31 - 1)
    samples: SampleConfig = SampleConfig()

    @field_validator("channels")
    @classmethod
    def _positive_channels(cls, value: tuple[int, ...]) -> tuple[int, ...]:
        if any(not 1 <= c <= 256 for c in value):
            raise ValueError(f"every channel count must be in 1..256, got {value}")
        return value


class Checkpoint(NamedTuple):
    """What :func:`train` hands to ``on_checkpoint`` and accepts as ``resume_from``. A plain tuple
    ``(iteration, state_dict_bytes, optimizer_state_bytes)`` resumes too (without the loss curve
    before it)."""

    iteration: int
    state_dict: bytes
    optimizer_state: bytes
    loss_curve: tuple[float, ...] = ()


@dataclass
class TrainingResult:
    state_dict: bytes
    optimizer_state: bytes
    iteration: int                      # last iteration done
    loss_curve: list[float]             # loss of iterations first_iteration, first_iteration + 1, ...
    first_iteration: int
    metrics: dict[str, float]           # empty when stopped early
    timings: dict[str, float]
    stopped: bool = False
    config: dict[str, Any] = field(default_factory=dict)

    def checkpoint(self) -> Checkpoint:
        return Checkpoint(self.iteration, self.state_dict, self.optimizer_state, tuple(self.loss_curve)
                          if self.first_iteration == 1 else ())


def _batch_seed(seed: int, iteration: int) -> int:
    return (seed * 1_000_003 + iteration) % (2**63 - 1)


def _optimizer(config: TrainingConfig, model: GraspNet) -> torch.optim.Optimizer:
    if config.optimizer == "adam":
        return torch.optim.Adam(model.parameters(), lr=config.lr)
    return torch.optim.SGD(model.parameters(), lr=config.lr, momentum=0.9)


def _to_bytes(obj) -> bytes:
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    return buffer.getvalue()


def compute_loss(output: torch.Tensor, samples: Samples, loss: str = "mse") -> torch.Tensor:
    """``output``: N x 3 (Q, O1, O2). Q against the label for every sample, the angle pair against
    (cos 2Phi, sin 2Phi) for the positives only."""
    fn = LOSSES[loss]
    total = fn(output[:, 0], samples.quality)
    if samples.positive.any():
        total = total + fn(output[samples.positive, 1:], encode_angle(samples.angle[samples.positive]))
    return total


def hover_heat_maps(model: GraspNet, samples: SampleGenerator) -> list[torch.Tensor]:
    """The current Q map of each hover frame (one full-frame pass each)."""
    was_training = model.training
    model.eval()
    with torch.no_grad():
        maps = [model(frame)[0, 0] for frame in samples.sources[:samples.hover_count]]
    model.train(was_training)
    return maps


def evaluate(model: GraspNet, samples: Samples, loss: str = "mse", chunk: int = 256) -> dict[str, float]:
    """Q accuracy (threshold 0.5) and mean absolute angle error (rad) on the positives; also the
    error on positives whose label is not clamped (|rotation| < 45 deg, the paper's 0.09 rad)."""
    was_training = model.training
    model.eval()
    with torch.inference_mode():
        output = torch.cat([model(samples.images[i:i + chunk]).flatten(1)
                            for i in range(0, len(samples.images), chunk)])
        value = float(compute_loss(output, samples, loss))
    model.train(was_training)
    q, positive = output[:, 0], samples.positive
    predicted = q > 0.5
    # keys without a value (no positives, say) are left out rather than NaN, which JSON lacks
    metrics = {
        "q_accuracy": float((predicted == positive).float().mean()),
        "loss": value,
        "samples": float(len(q)),
    }
    if positive.any():
        metrics["positive_recall"] = float(predicted[positive].float().mean())
        phi = decode_angle(output[positive, 1], output[positive, 2])
        error = (phi - samples.angle[positive]).abs()
        metrics["angle_error_rad"] = float(error.mean())
        in_range = samples.angle[positive].abs() < PHI_LIMIT - 1e-6
        if in_range.any():
            metrics["angle_error_in_range_rad"] = float(error[in_range].mean())
    if (~positive).any():
        metrics["negative_accuracy"] = float((~predicted[~positive]).float().mean())
    return metrics


def _resume(resume_from, model: GraspNet, optimizer: torch.optim.Optimizer,
            iterations: int) -> tuple[int, list[float], int]:
    if len(resume_from) not in (3, 4):
        raise ValueError("resume_from: expected (iteration, state_dict_bytes, optimizer_state_bytes"
                         "[, loss_curve])")
    iteration, weights, optimizer_state = resume_from[:3]
    curve = list(resume_from[3]) if len(resume_from) == 4 else []
    if not isinstance(iteration, int) or not 0 <= iteration <= iterations:
        raise ValueError(f"resume_from: iteration {iteration!r} is not in 0..{iterations}")
    try:
        model.load_state_dict(state_dict_from_bytes(weights))
        optimizer.load_state_dict(torch.load(io.BytesIO(optimizer_state), map_location="cpu",
                                             weights_only=True))
    except Exception as exc:  # noqa: BLE001 - size mismatches, truncated or foreign bytes alike
        raise ValueError(f"resume_from: the checkpoint does not fit this network: {exc}") from exc
    if curve and len(curve) != iteration:
        raise ValueError(f"resume_from: the loss curve has {len(curve)} entries for iteration {iteration}")
    return iteration, curve, (1 if curve or iteration == 0 else iteration + 1)


# glibc's mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_GLIBC_DEFAULT_THRESHOLD = 128 * 1024
_MMAP_THRESHOLD_MAX = 32 * 1024 * 1024  # the largest glibc accepts on 64-bit


@contextlib.contextmanager
def _batch_memory_reused() -> Any:
    """Keep the memory of freed batches for the next ones while training.

    glibc hands out a block over its mmap threshold as fresh pages and returns them to the
    system when freed (or trims the heap's top). A batch's tensors (25 MB of crops, as many
    again for the sampling grid and the jitter) then arrive every iteration as new pages that
    the kernel must fault in and zero: measured on the 2-core development machine, generating a
    batch took 34.6 ms that way and 11.1 ms with its memory reused, and the step 37 vs 33 ms.
    Raising both thresholds for the run keeps the blocks in the heap; they go back afterwards.
    Elsewhere than glibc this does nothing."""
    try:
        libc = ctypes.CDLL("libc.so.6")
        mallopt, malloc_trim = libc.mallopt, libc.malloc_trim
    except (OSError, AttributeError):
        yield
        return
    mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_MAX)
    mallopt(_M_TRIM_THRESHOLD, 1024 ** 3)
    try:
        yield
    finally:
        mallopt(_M_MMAP_THRESHOLD, _GLIBC_DEFAULT_THRESHOLD)
        mallopt(_M_TRIM_THRESHOLD, _GLIBC_DEFAULT_THRESHOLD)
        malloc_trim(0)


def train(hover_frames: Sequence[np.ndarray] | np.ndarray,
          config: TrainingConfig | Mapping[str, Any] | None = None,
          negatives_from: Sequence[np.ndarray] = (),
          on_progress: Callable[[int, float], None] | None = None,
          on_checkpoint: Callable[[Checkpoint], None] | None = None,
          should_stop: Callable[[], bool] | None = None,
          resume_from: Checkpoint | tuple | None = None) -> TrainingResult:
    """Train a GraspNet for one pick step.

    ``hover_frames``: the step's hover frame followed by its extra examples (RGB uint8 HxWx3);
    ``negatives_from``: other demonstrations' pick-step hover frames. ``on_progress(iteration,
    loss)`` runs after every iteration (throttle on the caller's side if needed);
    ``on_checkpoint(checkpoint)`` every ``checkpoint_every`` iterations and after the last one;
    ``should_stop()`` is polled before every iteration (one iteration is well under a second) and
    ends the run early, without metrics and without a final checkpoint.
    """
    config = config if isinstance(config, TrainingConfig) else TrainingConfig.model_validate(config or {})
    started = time.perf_counter()
    previous_threads = torch.get_num_threads()
    if config.threads is not None:
        torch.set_num_threads(config.threads)
    # As the loss falls, gradients and Adam's moments drift into denormal floats, which x86 CPUs
    # handle in microcode: without this a run slows from ~50 to ~250 ms per iteration by its
    # 500th (measured by `cobot bench train`); flushing them to zero changes nothing that matters.
    flushing = torch.set_flush_denormal(True)
    scope = contextlib.ExitStack()
    scope.enter_context(_batch_memory_reused())
    try:
        samples = SampleGenerator(hover_frames, negatives_from, config.samples)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(config.seed)
            model = GraspNet(config.channels, config.fc_width)
        # channels-last weights and batches: a fifth faster per iteration on CPU than contiguous
        # ones (measured by `cobot bench train`); checkpoints are stored contiguous all the same
        model.to(memory_format=torch.channels_last).train()
        optimizer = _optimizer(config, model)
        start, curve, first = 0, [], 1
        if resume_from is not None:
            start, curve, first = _resume(resume_from, model, optimizer, config.iterations)
            log.info("resuming at iteration %d of %d", start, config.iterations)
        generator = torch.Generator()
        data_s = step_s = 0.0
        iteration, stopped = start, False
        for it in range(start + 1, config.iterations + 1):
            if should_stop is not None and should_stop():
                stopped = True
                break
            t0 = time.perf_counter()
            if config.samples.hard_negative_fraction > 0 and (
                    (it - 1) % config.hard_negative_every == 0 or it == start + 1):
                samples.update_hard_negatives(hover_heat_maps(model, samples))
            batch = samples.generate(config.batch_size, generator.manual_seed(_batch_seed(config.seed, it)))
            images = batch.images.contiguous(memory_format=torch.channels_last)
            t1 = time.perf_counter()
            loss = compute_loss(model(images).flatten(1), batch, config.loss)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            value = loss.item()
            t2 = time.perf_counter()
            data_s += t1 - t0
            step_s += t2 - t1
            iteration = it
            curve.append(value)
            if on_progress is not None:
                on_progress(it, value)
            if on_checkpoint is not None and (it % config.checkpoint_every == 0 or it == config.iterations):
                on_checkpoint(Checkpoint(it, state_dict_to_bytes(model.state_dict()),
                                         _to_bytes(optimizer.state_dict()),
                                         tuple(curve) if first == 1 else ()))
        metrics: dict[str, float] = {}
        eval_s = 0.0
        if not stopped:
            t0 = time.perf_counter()
            held_out = SampleGenerator(hover_frames, negatives_from, config.samples).generate(
                config.eval_samples, torch.Generator().manual_seed(config.eval_seed))
            metrics = evaluate(model, held_out, config.loss)
            metrics["symmetry"] = float(samples.symmetry)  # what the angle labels assumed
            eval_s = time.perf_counter() - t0
        total = time.perf_counter() - started
        done = iteration - start
        timings = {
            "total_s": total,
            "data_s": data_s,
            "step_s": step_s,
            "eval_s": eval_s,
            "data_share": data_s / total if total > 0 else 0.0,
            "iterations": float(done),
            "samples_per_s": done * config.batch_size / total if total > 0 else 0.0,
        }
        log.info("trained %d iterations in %.1f s (%.0f%% generating samples)%s", done, total,
                 100 * timings["data_share"], " (stopped)" if stopped else "")
        return TrainingResult(state_dict_to_bytes(model.state_dict()), _to_bytes(optimizer.state_dict()),
                              iteration, curve, first, metrics, timings, stopped,
                              config.model_dump(mode="json"))
    finally:
        scope.close()
        torch.set_num_threads(previous_threads)
        if flushing:
            torch.set_flush_denormal(False)
