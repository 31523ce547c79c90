"""Demonstrations in the dataset store: create, list, edit, and record steps into them.

Every function takes a :class:`~sqlalchemy.orm.Session` and runs exactly one transaction of its
own, so each write (a step together with its frame, a deletion together with the frames it leaves
unused) happens whole or not at all. The session must not be inside a transaction already.

Step positions are 0-based and contiguous within a demonstration. Edits of one demonstration are
serialized: every transaction that changes its steps first locks the demonstration's row
(``SELECT ... FOR UPDATE`` on PostgreSQL; on SQLite ``BEGIN IMMEDIATE`` already makes writers
take turns), so two concurrent inserts can never compute the same position. Positions are shifted
in two phases (out of the way by a large offset, then to their final values) because both
databases check the unique ``(demonstration_id, position)`` constraint row by row, not at the end
of the statement.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from sqlalchemy import delete, func, select, update
from sqlalchemy.orm import Session, selectinload

from server.core.vocabulary import ACTIONS, CONTROLLER_ACTIONS, CONTROLLER_NAMES, controller_runs
from server.db.models import Demonstration, Example, Frame, Step, utcnow
from server.errors import InvalidRequest, NotFound, check_id
from server.geometry import QUATERNION_TOLERANCE
from server.services import frames
from sim_backend.kinematics import JOINT_LOWER, JOINT_UPPER, Workspace
from sim_backend.robot import MotionRefused, Pose, RobotState

PICK_NEEDS_HOVER = ("a pick step needs a step before it (its hover pose p_hover): record a hover "
                    "'move' step above the object first")
_SHIFT = 1_000_000  # more than any demonstration's step count
_PARKED = 3 * _SHIFT  # where a step being moved waits while the others shift


class Kinematics(Protocol):
    """What :func:`update_step` needs to keep a step's pose and joints consistent
    (``server.services.robot.RobotService`` provides it)."""

    def forward_kinematics(self, joint_positions: Sequence[float]) -> Pose: ...
    def inverse_kinematics(self, pose: Pose, seed: Sequence[float]) -> np.ndarray: ...


@dataclass(frozen=True)
class Snapshot:
    """What the robot knew at one instant: where it was and what its wrist camera saw."""

    ee_position: tuple[float, ...]
    ee_orientation: tuple[float, ...]
    joint_positions: tuple[float, ...]
    gripper_width: float
    png: bytes | None = None
    width: int = 0
    height: int = 0

    @classmethod
    def of(cls, state: RobotState, rgb: np.ndarray | None) -> Snapshot:
        """A snapshot of ``state`` with the camera image ``rgb`` PNG-encoded (done here, before any
        transaction starts, so that the database is not locked while it is encoded)."""
        png = frames.encode_png(rgb) if rgb is not None else None
        height, width = rgb.shape[:2] if rgb is not None else (0, 0)
        return cls(ee_position=tuple(map(float, state.ee_pose.position)),
                   ee_orientation=tuple(map(float, state.ee_pose.orientation)),
                   joint_positions=tuple(map(float, state.joint_positions)),
                   gripper_width=float(state.gripper_width), png=png, width=width, height=height)


@dataclass(frozen=True)
class DemonstrationSummary:
    demonstration: Demonstration
    step_count: int


@dataclass(frozen=True)
class DemonstrationPage:
    items: list[DemonstrationSummary]
    total: int


@dataclass(frozen=True)
class DemonstrationDetail:
    demonstration: Demonstration
    steps: list[Step]
    """In order of position."""
    example_counts: dict[int, int]
    """Extra examples per step id (absent: none)."""


# -- transactions and locks -------------------------------------------------------------------


@contextmanager
def _transaction(session: Session) -> Iterator[Session]:
    # Objects loaded by earlier transactions of this session may be stale: start from a clean
    # identity map (they stay readable, detached, for whoever holds them).
    session.expunge_all()
    with session.begin():
        yield session


def _demonstration(session: Session, demonstration_id: int, lock: bool = False) -> Demonstration:
    check_id(demonstration_id, "demonstration")
    query = select(Demonstration).where(Demonstration.id == demonstration_id)
    if lock:
        query = query.with_for_update()  # SQLite: no-op (writers are serialized already)
    demonstration = session.scalar(query)
    if demonstration is None:
        raise NotFound(f"demonstration {demonstration_id} does not exist")
    return demonstration


def _lock_for_edit(session: Session, demonstration_id: int) -> Demonstration:
    """The demonstration, locked against concurrent edits until the transaction ends."""
    demonstration = _demonstration(session, demonstration_id, lock=True)
    demonstration.updated_at = utcnow()
    return demonstration


def _step(session: Session, demonstration_id: int, step_id: int) -> Step:
    check_id(step_id, "step")
    step = session.get(Step, step_id)
    if step is None or step.demonstration_id != demonstration_id:
        raise NotFound(f"step {step_id} does not exist in demonstration {demonstration_id}")
    return step


def _step_count(session: Session, demonstration_id: int) -> int:
    return session.scalar(select(func.count()).select_from(Step)
                          .where(Step.demonstration_id == demonstration_id)) or 0


def _shift(session: Session, demonstration_id: int, start: int, stop: int, delta: int) -> None:
    """Add ``delta`` to the positions in ``[start, stop)`` of a demonstration's steps."""
    if start >= stop or delta == 0:
        return
    of_demo = Step.demonstration_id == demonstration_id
    session.execute(update(Step).where(of_demo, Step.position >= start, Step.position < stop)
                    .values(position=Step.position + _SHIFT))
    session.execute(update(Step)
                    .where(of_demo, Step.position >= start + _SHIFT, Step.position < stop + _SHIFT)
                    .values(position=Step.position - _SHIFT + delta))


def _check_first_step_is_not_a_pick(session: Session, demonstration_id: int, why: str) -> None:
    first = session.scalar(select(Step).where(Step.demonstration_id == demonstration_id,
                                              Step.position == 0))
    if first is not None and first.action == "pick":
        raise InvalidRequest(f"{why} would make pick step {first.id} the first step; {PICK_NEEDS_HOVER}")


# -- validation -------------------------------------------------------------------------------


def check_action(action: str) -> str:
    if action not in ACTIONS:
        raise InvalidRequest(f"action must be one of {', '.join(ACTIONS)}; got {action!r}")
    return action


def check_controller(controller: str | None, action: str) -> str | None:
    if controller is None:
        return None
    if controller not in CONTROLLER_NAMES:
        raise InvalidRequest(f"unknown controller {controller!r}: use one of "
                             f"{', '.join(CONTROLLER_NAMES)} (or null for the action's default)")
    if not controller_runs(controller, action):
        raise InvalidRequest(f"controller {controller!r} only runs "
                             f"{' and '.join(CONTROLLER_ACTIONS[controller])} steps; "
                             f"this step is a {action!r} step")
    return controller


def check_position(position: Sequence[float], workspace: Workspace) -> list[float]:
    values = _finite(position, "ee_position", 3)
    if not workspace.contains(values):
        raise InvalidRequest(f"ee_position {_fmt(values)} is outside the robot's workspace: "
                             f"{workspace.describe_violation(values)}")
    return values


def check_orientation(orientation: Sequence[float]) -> list[float]:
    """The unit quaternion (x, y, z, w), normalized; refused unless its norm is 1 within 1e-3."""
    values = _finite(orientation, "ee_orientation", 4)
    norm = math.sqrt(sum(v * v for v in values))
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        raise InvalidRequest(f"ee_orientation must be a unit quaternion (x, y, z, w): its norm is "
                             f"{norm:.4f}, not 1 within {QUATERNION_TOLERANCE}")
    return [v / norm for v in values]


def check_joints(joint_positions: Sequence[float]) -> list[float]:
    values = _finite(joint_positions, "joint_positions", 7)
    bad = [f"joint {i + 1} = {v:.4f} rad is outside [{lo:.4f}, {hi:.4f}]"
           for i, (v, lo, hi) in enumerate(zip(values, JOINT_LOWER, JOINT_UPPER, strict=True))
           if not lo <= v <= hi]
    if bad:
        raise InvalidRequest("joint_positions beyond the joint limits: " + "; ".join(bad))
    return values


def _finite(values: Sequence[float], what: str, length: int) -> list[float]:
    out = [float(v) for v in values]
    if len(out) != length:
        raise InvalidRequest(f"{what} needs {length} values, got {len(out)}")
    if not all(math.isfinite(v) for v in out):
        raise InvalidRequest(f"{what} must be finite numbers, got {out}")
    return out


def _fmt(values: Sequence[float]) -> str:
    return "(" + ", ".join(f"{v:.3f}" for v in values) + ")"


# -- demonstrations ---------------------------------------------------------------------------


def create_demonstration(session: Session, name: str, description: str = "") -> Demonstration:
    with _transaction(session):
        demonstration = Demonstration(name=name, description=description)
        session.add(demonstration)
        session.flush()
    return demonstration


def list_demonstrations(session: Session, offset: int = 0, limit: int = 50) -> DemonstrationPage:
    """Newest first, each with its number of steps."""
    step_count = (select(func.count(Step.id)).where(Step.demonstration_id == Demonstration.id)
                  .correlate(Demonstration).scalar_subquery())
    with _transaction(session):
        total = session.scalar(select(func.count()).select_from(Demonstration)) or 0
        rows = session.execute(
            select(Demonstration, step_count)
            .order_by(Demonstration.created_at.desc(), Demonstration.id.desc())
            .offset(offset).limit(limit)
        ).all()
    return DemonstrationPage([DemonstrationSummary(demo, count) for demo, count in rows], total)


def get_demonstration(session: Session, demonstration_id: int) -> DemonstrationDetail:
    with _transaction(session):
        return _detail(session, _demonstration(session, demonstration_id))


def _detail(session: Session, demonstration: Demonstration) -> DemonstrationDetail:
    steps = list(session.scalars(select(Step).where(Step.demonstration_id == demonstration.id)
                                 .order_by(Step.position)))
    counts = dict(session.execute(
        select(Example.step_id, func.count(Example.id)).join(Step, Example.step_id == Step.id)
        .where(Step.demonstration_id == demonstration.id).group_by(Example.step_id)
    ).all())
    return DemonstrationDetail(demonstration, steps, counts)


def update_demonstration(session: Session, demonstration_id: int, name: str | None = None,
                         description: str | None = None) -> Demonstration:
    with _transaction(session):
        demonstration = _lock_for_edit(session, demonstration_id)
        if name is not None:
            demonstration.name = name
        if description is not None:
            demonstration.description = description
    return demonstration


def duplicate_demonstration(session: Session, demonstration_id: int,
                            name: str | None = None) -> DemonstrationDetail:
    """A new demonstration with copies of the steps and their examples; frames are shared."""
    with _transaction(session):
        source = _demonstration(session, demonstration_id, lock=True)  # a consistent copy
        steps = session.scalars(select(Step).where(Step.demonstration_id == source.id)
                                .order_by(Step.position).options(selectinload(Step.examples))).all()
        copy = Demonstration(name=name if name is not None else _copy_name(source.name),
                             description=source.description)
        session.add(copy)
        for step in steps:
            copy.steps.append(Step(
                position=step.position, action=step.action, ee_position=list(step.ee_position),
                ee_orientation=list(step.ee_orientation), joint_positions=list(step.joint_positions),
                gripper_width=step.gripper_width, controller=step.controller, frame_id=step.frame_id,
                examples=[Example(frame_id=e.frame_id, ee_position=list(e.ee_position),
                                  ee_orientation=list(e.ee_orientation),
                                  joint_positions=list(e.joint_positions)) for e in step.examples],
            ))
        session.flush()
        return _detail(session, copy)


def _copy_name(name: str) -> str:
    suffix = " (copy)"
    return name[:200 - len(suffix)] + suffix


def delete_demonstration(session: Session, demonstration_id: int) -> None:
    """Delete a demonstration, its steps and their examples, and the frames nothing else uses."""
    with _transaction(session):
        _demonstration(session, demonstration_id, lock=True)
        step_frames = select(Step.frame_id).where(Step.demonstration_id == demonstration_id)
        example_frames = (select(Example.frame_id).join(Step, Example.step_id == Step.id)
                          .where(Step.demonstration_id == demonstration_id))
        frame_ids = set(session.scalars(step_frames)) | set(session.scalars(example_frames))
        session.execute(delete(Demonstration).where(Demonstration.id == demonstration_id),
                        execution_options={"synchronize_session": False})
        session.expunge_all()  # the database cascaded to rows this session may hold
        frames.delete_orphans(session, {f for f in frame_ids if f is not None})


# -- steps ------------------------------------------------------------------------------------


def count_steps(session: Session, demonstration_id: int) -> int:
    with _transaction(session):
        _demonstration(session, demonstration_id)
        return _step_count(session, demonstration_id)


def get_step(session: Session, demonstration_id: int, step_id: int) -> tuple[Step, int]:
    """The step and its number of extra examples."""
    with _transaction(session):
        _demonstration(session, demonstration_id)
        step = _step(session, demonstration_id, step_id)
        return step, _example_count(session, step.id)


def step_after(session: Session, demonstration_id: int, position: int) -> Step | None:
    """The step that follows ``position`` in the demonstration, if any."""
    with _transaction(session):
        return session.scalar(select(Step).where(Step.demonstration_id == demonstration_id,
                                                 Step.position == position + 1))


def _example_count(session: Session, step_id: int) -> int:
    return session.scalar(select(func.count(Example.id)).where(Example.step_id == step_id)) or 0


def add_step(session: Session, demonstration_id: int, action: str, snapshot: Snapshot,
             position: int | None = None, controller: str | None = None) -> Step:
    """Insert a step (with its frame, if the snapshot has one) at ``position``, shifting the
    steps from there on back by one; ``None`` appends it."""
    check_action(action)
    check_controller(controller, action)
    with _transaction(session):
        _lock_for_edit(session, demonstration_id)
        count = _step_count(session, demonstration_id)
        if position is None:
            position = count
        elif not 0 <= position <= count:
            raise InvalidRequest(f"position {position} is out of range: demonstration "
                                 f"{demonstration_id} has {count} steps, so use 0 to {count}")
        if action == "pick" and position == 0:
            raise InvalidRequest(PICK_NEEDS_HOVER)
        frame = _store_frame(session, snapshot)
        _shift(session, demonstration_id, position, count, +1)
        step = Step(demonstration_id=demonstration_id, position=position, action=action,
                    ee_position=list(snapshot.ee_position), ee_orientation=list(snapshot.ee_orientation),
                    joint_positions=list(snapshot.joint_positions), gripper_width=snapshot.gripper_width,
                    controller=controller, frame_id=frame.id if frame is not None else None)
        _insert_step(session, step)
    return step


def _store_frame(session: Session, snapshot: Snapshot):
    if snapshot.png is None:
        return None
    return frames.store_png(session, snapshot.png, snapshot.width, snapshot.height)


def _insert_step(session: Session, step: Step) -> None:
    session.add(step)
    session.flush()


def update_step(session: Session, demonstration_id: int, step_id: int, changes: Mapping[str, Any],
                kinematics: Kinematics | None = None, workspace: Workspace | None = None) -> Step:
    """Change a step's ``action``, ``controller``, ``ee_position``, ``ee_orientation`` and/or
    ``joint_positions`` (the keys present in ``changes``).

    A pose without joints gets its joints by inverse kinematics (seeded with the step's joints, so
    the arm keeps its configuration), joints without a pose get their pose by forward kinematics;
    both need ``kinematics``. Given both, they are stored as given.
    """
    unknown = set(changes) - {"action", "controller", "ee_position", "ee_orientation", "joint_positions"}
    if unknown:
        raise InvalidRequest(f"cannot change {', '.join(sorted(unknown))} of a step")
    workspace = workspace or Workspace()
    position = check_position(changes["ee_position"], workspace) if "ee_position" in changes else None
    orientation = check_orientation(changes["ee_orientation"]) if "ee_orientation" in changes else None
    joints = check_joints(changes["joint_positions"]) if "joint_positions" in changes else None
    with _transaction(session):
        _lock_for_edit(session, demonstration_id)
        step = _step(session, demonstration_id, step_id)
        action = check_action(changes["action"]) if "action" in changes else step.action
        controller = changes["controller"] if "controller" in changes else step.controller
        check_controller(controller, action)
        if step.action == "pick" and action != "pick":
            examples = _example_count(session, step.id)
            if examples:
                raise InvalidRequest(f"step {step_id} has {examples} extra examples of its pick: "
                                     f"delete them before making it a {action!r} step")

        pose_changed = position is not None or orientation is not None
        if pose_changed or joints is not None:
            if kinematics is None and (pose_changed != (joints is not None)):
                raise InvalidRequest("give the pose and the joints together (no kinematics here)")
            new_position = position if position is not None else list(step.ee_position)
            new_orientation = orientation if orientation is not None else list(step.ee_orientation)
            if joints is None:
                try:
                    joints = [float(v) for v in kinematics.inverse_kinematics(
                        Pose(tuple(new_position), tuple(new_orientation)), step.joint_positions)]
                except MotionRefused as exc:
                    raise InvalidRequest(f"the new pose of step {step_id} is unreachable: {exc}") from None
                check_joints(joints)
            elif not pose_changed:
                reached = kinematics.forward_kinematics(joints)
                new_position, new_orientation = list(reached.position), list(reached.orientation)
                if not workspace.contains(new_position):
                    raise InvalidRequest(
                        f"these joint_positions put the end effector at {_fmt(new_position)}, outside "
                        f"the robot's workspace: {workspace.describe_violation(new_position)}")
            step.ee_position = [float(v) for v in new_position]
            step.ee_orientation = [float(v) for v in new_orientation]
            step.joint_positions = joints
        step.action, step.controller = action, controller
        session.flush()
        if action == "pick":
            _check_first_step_is_not_a_pick(session, demonstration_id, f"making step {step_id} a pick")
    return step


def rerecord_step(session: Session, demonstration_id: int, step_id: int, snapshot: Snapshot) -> Step:
    """Replace a step's pose, joints, gripper width and frame by a new snapshot."""
    with _transaction(session):
        _lock_for_edit(session, demonstration_id)
        step = _step(session, demonstration_id, step_id)
        old_frame = step.frame_id
        frame = _store_frame(session, snapshot)
        step.ee_position = list(snapshot.ee_position)
        step.ee_orientation = list(snapshot.ee_orientation)
        step.joint_positions = list(snapshot.joint_positions)
        step.gripper_width = snapshot.gripper_width
        step.frame_id = frame.id if frame is not None else None
        session.flush()
        if old_frame is not None and old_frame != step.frame_id:
            frames.delete_orphans(session, {old_frame})
    return step


def move_step(session: Session, demonstration_id: int, step_id: int, position: int) -> DemonstrationDetail:
    """Move a step to ``position``; the steps in between close up behind it."""
    with _transaction(session):
        demonstration = _lock_for_edit(session, demonstration_id)
        step = _step(session, demonstration_id, step_id)
        count = _step_count(session, demonstration_id)
        if not 0 <= position < count:
            raise InvalidRequest(f"position {position} is out of range: demonstration "
                                 f"{demonstration_id} has {count} steps, so use 0 to {count - 1}")
        old = step.position
        if position != old:
            session.execute(update(Step).where(Step.id == step.id).values(position=_PARKED))
            if position > old:
                _shift(session, demonstration_id, old + 1, position + 1, -1)
            else:
                _shift(session, demonstration_id, position, old, +1)
            session.execute(update(Step).where(Step.id == step.id).values(position=position))
            _check_first_step_is_not_a_pick(session, demonstration_id, f"moving step {step_id}")
        return _detail(session, demonstration)


def delete_step(session: Session, demonstration_id: int, step_id: int) -> None:
    """Delete a step and its examples, close the gap, and delete the frames left unused."""
    with _transaction(session):
        _lock_for_edit(session, demonstration_id)
        step = _step(session, demonstration_id, step_id)
        position = step.position
        frame_ids = {step.frame_id} | set(session.scalars(select(Example.frame_id)
                                                          .where(Example.step_id == step.id)))
        count = _step_count(session, demonstration_id)
        session.execute(delete(Step).where(Step.id == step.id),
                        execution_options={"synchronize_session": False})
        session.expunge(step)
        _shift(session, demonstration_id, position + 1, count, -1)
        _check_first_step_is_not_a_pick(session, demonstration_id, f"deleting step {step_id}")
        frames.delete_orphans(session, {f for f in frame_ids if f is not None})


# -- examples of pick steps -------------------------------------------------------------------


def add_example(session: Session, demonstration_id: int, step_id: int, snapshot: Snapshot) -> Example:
    """Store an extra hover frame (and the pose it was seen from) for a pick step."""
    if snapshot.png is None:
        raise InvalidRequest("an example needs a camera frame")
    with _transaction(session):
        _lock_for_edit(session, demonstration_id)
        step = _step(session, demonstration_id, step_id)
        if step.action != "pick":
            raise InvalidRequest(f"step {step_id} is a {step.action!r} step: extra examples belong "
                                 "to pick steps only")
        frame = _store_frame(session, snapshot)
        step.wants_example = False
        example = Example(step_id=step.id, frame_id=frame.id, ee_position=list(snapshot.ee_position),
                          ee_orientation=list(snapshot.ee_orientation),
                          joint_positions=list(snapshot.joint_positions))
        session.add(example)
        session.flush()
    return example


def list_examples(session: Session, demonstration_id: int, step_id: int) -> list[Example]:
    with _transaction(session):
        _demonstration(session, demonstration_id)
        step = _step(session, demonstration_id, step_id)
        return list(session.scalars(select(Example).where(Example.step_id == step.id)
                                    .order_by(Example.id)))


def delete_example(session: Session, demonstration_id: int, step_id: int, example_id: int) -> None:
    with _transaction(session):
        _lock_for_edit(session, demonstration_id)
        step = _step(session, demonstration_id, step_id)
        check_id(example_id, "example")
        example = session.get(Example, example_id)
        if example is None or example.step_id != step.id:
            raise NotFound(f"example {example_id} does not exist for step {step_id} of "
                           f"demonstration {demonstration_id}")
        frame_id = example.frame_id
        session.delete(example)
        session.flush()
        frames.delete_orphans(session, {frame_id})


# -- putting steps back (undo) ----------------------------------------------------------------


@dataclass(frozen=True)
class StoredFrame:
    """A frame's bytes, kept so that a step can get it back after the frame was deleted."""

    png: bytes
    width: int
    height: int


def step_record(session: Session, demonstration_id: int, step_id: int) -> dict[str, Any]:
    """Everything :func:`restore_step` needs to put the step back as it is now: its fields, its
    examples, and the frames they use (``frames``: frame id -> :class:`StoredFrame`)."""
    with _transaction(session):
        _demonstration(session, demonstration_id)
        step = _step(session, demonstration_id, step_id)
        examples = list(session.scalars(select(Example).where(Example.step_id == step.id)
                                        .order_by(Example.id)))
        frame_ids = {step.frame_id} | {e.frame_id for e in examples}
        stored = {}
        for frame_id in frame_ids - {None}:
            frame = session.get(Frame, frame_id)
            if frame is not None:
                stored[frame_id] = StoredFrame(frame.png, frame.width, frame.height)
        return {
            "step_id": step.id, "position": step.position, "action": step.action,
            "ee_position": list(step.ee_position), "ee_orientation": list(step.ee_orientation),
            "joint_positions": list(step.joint_positions), "gripper_width": step.gripper_width,
            "controller": step.controller, "frame_id": step.frame_id,
            "wants_example": bool(step.wants_example),
            "examples": [{"frame_id": e.frame_id, "ee_position": list(e.ee_position),
                          "ee_orientation": list(e.ee_orientation),
                          "joint_positions": list(e.joint_positions)}
                         for e in examples],
            "frames": stored,
        }


def _frame_back(session: Session, record: Mapping[str, Any], frame_id: int | None) -> int | None:
    if frame_id is None:
        return None
    kept: StoredFrame | None = record["frames"].get(frame_id)
    if kept is None:  # still stored, or lost: the step keeps the id it had if the row is there
        return frame_id if session.get(Frame, frame_id) is not None else None
    return frames.store_png(session, kept.png, kept.width, kept.height).id


def restore_step(session: Session, demonstration_id: int, record: Mapping[str, Any]) -> Step:
    """Insert a deleted step back at its position (the steps from there on move down), with its
    examples and frames (a new id)."""
    with _transaction(session):
        _lock_for_edit(session, demonstration_id)
        count = _step_count(session, demonstration_id)
        position = min(record["position"], count)
        _shift(session, demonstration_id, position, count, +1)
        step = Step(demonstration_id=demonstration_id, position=position, action=record["action"],
                    ee_position=record["ee_position"], ee_orientation=record["ee_orientation"],
                    joint_positions=record["joint_positions"], gripper_width=record["gripper_width"],
                    controller=record["controller"],
                    frame_id=_frame_back(session, record, record["frame_id"]),
                    wants_example=record["wants_example"])
        _insert_step(session, step)
        for example in record["examples"]:
            frame_id = _frame_back(session, record, example["frame_id"])
            if frame_id is not None:
                session.add(Example(step_id=step.id, frame_id=frame_id, ee_position=example["ee_position"],
                                    ee_orientation=example["ee_orientation"],
                                    joint_positions=example["joint_positions"]))
        session.flush()
        _check_first_step_is_not_a_pick(session, demonstration_id, "putting the step back")
    return step


def restore_recording(session: Session, demonstration_id: int, record: Mapping[str, Any]) -> Step:
    """Give a re-recorded step back the pose, joints, gripper width and frame it had."""
    with _transaction(session):
        _lock_for_edit(session, demonstration_id)
        step = _step(session, demonstration_id, record["step_id"])
        old_frame = step.frame_id
        step.ee_position, step.ee_orientation = record["ee_position"], record["ee_orientation"]
        step.joint_positions, step.gripper_width = record["joint_positions"], record["gripper_width"]
        step.frame_id = _frame_back(session, record, record["frame_id"])
        session.flush()
        if old_frame is not None and old_frame != step.frame_id:
            frames.delete_orphans(session, {old_frame})
    return step
