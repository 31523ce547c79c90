"""The dataset store: demonstrations, their steps, camera frames and extra examples.

Frames are PNG bytes in the database, deduplicated by sha256, so a worker on another machine
needs nothing but the database. Poses are stored as the robot reports them: position in metres
and quaternion (x, y, z, w), both in the robot base frame.
"""

from __future__ import annotations

from datetime import UTC, datetime

from sqlalchemy import (
    JSON,
    Boolean,
    CheckConstraint,
    DateTime,
    Float,
    ForeignKey,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Text,
    UniqueConstraint,
    false,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

from server.core.vocabulary import ACTIONS

# Stable constraint names, so that migrations are identical on SQLite and PostgreSQL.
NAMING = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


def utcnow() -> datetime:
    return datetime.now(UTC)


def as_utc(value: datetime) -> datetime:
    """A timestamp read back from the database, with its zone: SQLite returns them without
    one, and they were written in UTC."""
    return value.replace(tzinfo=UTC) if value.tzinfo is None else value


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING)


class Frame(Base):
    """A wrist-camera image, stored once however many steps and examples use it."""

    __tablename__ = "frames"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    sha256: Mapped[str] = mapped_column(String(64), unique=True)
    png: Mapped[bytes] = mapped_column(LargeBinary)
    width: Mapped[int] = mapped_column(Integer)
    height: Mapped[int] = mapped_column(Integer)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class Demonstration(Base):
    __tablename__ = "demonstrations"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    description: Mapped[str] = mapped_column(Text, default="")
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow, index=True)
    updated_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow, onupdate=utcnow)

    steps: Mapped[list[Step]] = relationship(
        back_populates="demonstration", order_by="Step.position", cascade="all, delete-orphan",
        passive_deletes=True,
    )


class Step(Base):
    """One recorded step: where the robot was, what it did there and what the camera saw."""

    __tablename__ = "steps"
    __table_args__ = (
        UniqueConstraint("demonstration_id", "position", name="uq_steps_demonstration_position"),
        CheckConstraint(f"action IN ({', '.join(repr(a) for a in ACTIONS)})", name="action"),
        CheckConstraint("position >= 0", name="position_non_negative"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    demonstration_id: Mapped[int] = mapped_column(
        ForeignKey("demonstrations.id", ondelete="CASCADE"), index=True)
    position: Mapped[int] = mapped_column(Integer)
    """0-based place in the demonstration; contiguous within a demonstration."""
    action: Mapped[str] = mapped_column(String(8))
    ee_position: Mapped[list[float]] = mapped_column(JSON)
    ee_orientation: Mapped[list[float]] = mapped_column(JSON)
    joint_positions: Mapped[list[float]] = mapped_column(JSON)
    gripper_width: Mapped[float] = mapped_column(Float)
    controller: Mapped[str | None] = mapped_column(String(40), nullable=True)
    """Controller override; ``None`` uses the default for the action."""
    frame_id: Mapped[int | None] = mapped_column(ForeignKey("frames.id"), nullable=True, index=True)
    wants_example: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false())
    """A replay of this pick step missed its object: record another example (seed 001,
    section 6, active learning); cleared when one is added."""
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow, onupdate=utcnow)

    demonstration: Mapped[Demonstration] = relationship(back_populates="steps")
    frame: Mapped[Frame | None] = relationship()
    examples: Mapped[list[Example]] = relationship(
        back_populates="step", order_by="Example.id", cascade="all, delete-orphan", passive_deletes=True)


class Example(Base):
    """An extra hover frame (and poses) for a pick step, from one more demonstration."""

    __tablename__ = "examples"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    step_id: Mapped[int] = mapped_column(ForeignKey("steps.id", ondelete="CASCADE"), index=True)
    frame_id: Mapped[int] = mapped_column(ForeignKey("frames.id"), index=True)
    ee_position: Mapped[list[float]] = mapped_column(JSON)
    ee_orientation: Mapped[list[float]] = mapped_column(JSON)
    joint_positions: Mapped[list[float]] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)

    step: Mapped[Step] = relationship(back_populates="examples")
    frame: Mapped[Frame] = relationship()


class ReplayRun(Base):
    """One replay of a demonstration (or of a range or a single step of it) and how each step
    went: the controller that ran it, its outcome, duration and details."""

    __tablename__ = "replay_runs"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    demonstration_id: Mapped[int | None] = mapped_column(
        ForeignKey("demonstrations.id", ondelete="SET NULL"), nullable=True, index=True)
    status: Mapped[str] = mapped_column(String(16))
    speed: Mapped[float] = mapped_column(Float)
    step_indices: Mapped[list[int]] = mapped_column(JSON)
    controller_overrides: Mapped[dict] = mapped_column(JSON, default=dict)
    """Step index (as a string key) -> controller name, for this run only."""
    results: Mapped[list[dict]] = mapped_column(JSON, default=list)
    current_index: Mapped[int | None] = mapped_column(Integer, nullable=True)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    server_id: Mapped[str | None] = mapped_column(String(200), nullable=True)
    """The server that runs (ran) it: host/pid/tag (:func:`server.services.replays.server_id`)."""
    heartbeat_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    """Last sign of life of that server while the run was active, by the database's clock."""
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow, index=True)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)


REPLAY_ACTIVE_STATUSES = ("running", "paused")
"""A replay in one of these is driven by its server; ``interrupted``: that server died."""


class StepEdit(Base):
    """A change to a demonstration's steps that can be undone (deleted, re-recorded, moved, an
    example added; the newest ``server.services.undo.UNDO_DEPTH`` per demonstration are kept).
    ``undo`` holds what it takes to put things back, with the PNG bytes of any frame the change
    may have left unused (and so deleted)."""

    __tablename__ = "step_edits"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    demonstration_id: Mapped[int] = mapped_column(
        ForeignKey("demonstrations.id", ondelete="CASCADE"), index=True)
    kind: Mapped[str] = mapped_column(String(16))
    """``delete`` | ``rerecord`` | ``move`` | ``example``."""
    label: Mapped[str] = mapped_column(String(200))
    """What was done, in the operator's words ("delete step 3 (pick)")."""
    undo: Mapped[dict] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


RUN_STATUSES = ("queued", "running", "succeeded", "failed", "cancelled")
ACTIVE_RUN_STATUSES = ("queued", "running")


class TrainingRun(Base):
    """Training of one step's model of a kind (``graspnet``: a pick step's GraspNet; see
    :mod:`server.services.training_kinds`). The row is the truth about the run: a worker claims
    it, writes progress, a heartbeat and checkpoints to it, and stops when it is cancelled here."""

    __tablename__ = "training_runs"
    __table_args__ = (
        CheckConstraint("status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')",
                        name="status"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    step_id: Mapped[int] = mapped_column(ForeignKey("steps.id", ondelete="CASCADE"), index=True)
    kind: Mapped[str] = mapped_column(String(32), default="graspnet", server_default="graspnet")
    """What is trained: a training kind's name (:func:`server.services.training_kinds.get_kind`)."""
    status: Mapped[str] = mapped_column(String(16), default="queued", index=True)
    config: Mapped[dict] = mapped_column(JSON)
    """The validated training configuration (hyper-parameters and network sizes)."""
    iteration: Mapped[int] = mapped_column(Integer, default=0)
    total_iterations: Mapped[int] = mapped_column(Integer)
    loss_curve: Mapped[list[float]] = mapped_column(JSON, default=list)
    """Loss of iterations 1, 2, ... up to ``iteration``."""
    metrics: Mapped[dict | None] = mapped_column(JSON, nullable=True)
    checkpoint: Mapped[bytes | None] = mapped_column(LargeBinary, nullable=True)
    """The latest model state_dict (for ``graspnet``: ``workers.graspnet.state_dict_to_bytes``)."""
    checkpoint_iteration: Mapped[int | None] = mapped_column(Integer, nullable=True)
    optimizer_state: Mapped[bytes | None] = mapped_column(LargeBinary, nullable=True)
    worker_id: Mapped[str | None] = mapped_column(String(200), nullable=True)
    heartbeat_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow, index=True)
    started_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
