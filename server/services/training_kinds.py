"""What the training-run machinery trains: one *kind* per learned skill.

The queue, the claim, the heartbeat, checkpoints, resume, progress events and test-while-training
(:mod:`server.services.training_runs`) are the same for every skill; a kind says only what is
particular to one: which steps it trains, how its configuration is validated, which data it reads
from the database, and the training function (a plain function of ``workers/`` that knows no row).

A new skill registers its kind here with :func:`register_kind` (one call) and gets the whole run
machinery: ``POST .../steps/{id}/train`` with ``{"kind": ...}``, ``GET /api/training-runs?kind=``,
the model's latest checkpoint for its controller.

Usage::

    kind = get_kind("graspnet")
    kind.check(session, step)                 # InvalidRequest if the step cannot be trained so
    data = kind.load(session, step)
    result = kind.train(data, kind.config.model_validate({}), on_progress=..., on_checkpoint=...,
                        should_stop=..., resume_from=None)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from pydantic import BaseModel
from sqlalchemy import select
from sqlalchemy.orm import Session

from server.db.models import Example, Step
from server.errors import InvalidRequest
from workers.training import TrainingConfig, TrainingResult, train

DEFAULT_KIND = "graspnet"
MAX_NEGATIVE_FRAMES = 32
"""Other demonstrations' hover frames used as negatives (the newest ones)."""

TrainFunction = Callable[..., TrainingResult]
"""``train(data, config, *, on_progress, on_checkpoint, should_stop, resume_from)``: the keyword
callbacks of :func:`workers.training.train`; returns a :class:`~workers.training.TrainingResult`."""


@dataclass(frozen=True)
class RunKind:
    name: str
    description: str
    config: type[BaseModel]
    """Validates a run's configuration (``extra="forbid"``: a misspelt field is a 422)."""
    check: Callable[[Session, Step], Any]
    """Raises :class:`InvalidRequest` saying why ``step`` cannot be trained by this kind."""
    load: Callable[[Session, Step], Any]
    """The training data of ``step``, read inside a transaction."""
    train: TrainFunction


_KINDS: dict[str, RunKind] = {}


def register_kind(kind: RunKind) -> RunKind:
    _KINDS[kind.name] = kind
    return kind


def get_kind(name: str) -> RunKind:
    """The kind called ``name``; :class:`InvalidRequest` naming the known ones otherwise."""
    try:
        return _KINDS[name]
    except KeyError:
        raise InvalidRequest(f"unknown training kind {name!r}: "
                             f"use one of {', '.join(sorted(_KINDS))}") from None


def kind_names() -> list[str]:
    return sorted(_KINDS)


# -- graspnet: the Smart grasp controller's network (seed 001) ---------------------------------


@dataclass
class TrainingData:
    hover_frames: list[np.ndarray]
    """The step's hover frame, then its examples' frames (RGB)."""
    negative_frames: list[np.ndarray]
    """Other demonstrations' hover frames (RGB): whatever they show is not this object."""


def decode_png(png: bytes) -> np.ndarray:
    bgr = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError("a stored frame could not be decoded")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def hover_step(session: Session, step: Step) -> Step | None:
    """The step before a pick step: the robot at p_hover, whose frame the network learns from."""
    return session.scalar(select(Step).where(Step.demonstration_id == step.demonstration_id,
                                             Step.position == step.position - 1))


def check_trainable(session: Session, step: Step) -> Step:
    """The hover step of ``step``; :class:`InvalidRequest` saying why if ``step`` cannot be trained."""
    if step.action != "pick":
        raise InvalidRequest(f"step {step.id} is a {step.action!r} step: only pick steps have a "
                             "grasp network to train")
    hover = hover_step(session, step)
    if hover is None or hover.frame_id is None:
        raise InvalidRequest(f"pick step {step.id} has no hover frame to train from: the step before "
                             "it must have a camera frame (record it again with the camera on)")
    return hover


def load_training_data(session: Session, step: Step) -> TrainingData:
    hover = check_trainable(session, step)
    positives = [decode_png(hover.frame.png)]
    examples = session.scalars(select(Example).where(Example.step_id == step.id).order_by(Example.id))
    positives += [decode_png(example.frame.png) for example in examples]
    negatives = []
    other_picks = session.scalars(select(Step).where(
        Step.action == "pick", Step.demonstration_id != step.demonstration_id)
        .order_by(Step.id.desc()).limit(MAX_NEGATIVE_FRAMES))
    for pick in other_picks:
        other_hover = hover_step(session, pick)
        if other_hover is not None and other_hover.frame is not None:
            negatives.append(decode_png(other_hover.frame.png))
    return TrainingData(positives, negatives)


def _train_graspnet(data: TrainingData, config: TrainingConfig, **callbacks) -> TrainingResult:
    return train(data.hover_frames, config, data.negative_frames, **callbacks)


GRASPNET = register_kind(RunKind(
    name="graspnet",
    description="the Smart grasp controller's GraspNet, from a pick step's hover frame and examples",
    config=TrainingConfig, check=check_trainable, load=load_training_data, train=_train_graspnet))
