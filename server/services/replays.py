"""Replays in the database: start a replay of stored steps, keep its ReplayRun row up to date,
list and read past runs."""

from __future__ import annotations

from datetime import UTC, datetime

from sqlalchemy import func, select, update

from server.controllers import StepTarget
from server.db.database import Database
from server.db.models import Demonstration, ReplayRun, Step
from server.errors import Conflict, InvalidRequest, NotFound, check_id
from server.services.replay import ReplayEngine, ReplayPlan
from server.services.replay import ReplayRun as RunState


def step_target(step: Step) -> StepTarget:
    return StepTarget(index=step.position, action=step.action, ee_position=tuple(step.ee_position),
                      ee_orientation=tuple(step.ee_orientation), joint_positions=tuple(step.joint_positions),
                      gripper_width=step.gripper_width, controller=step.controller, step_id=step.id)


class ReplayService:
    def __init__(self, database: Database, engine: ReplayEngine) -> None:
        self.database = database
        self.engine = engine
        engine.step_override = self.current_controller
        engine.on_update = self.store

    # -- starting --------------------------------------------------------------------------
    def start(self, demonstration_id: int, first: int | None = None, last: int | None = None,
              step_id: int | None = None, speed: float = 1.0,
              controllers: dict[int, str] | None = None,
              controllers_by_position: dict[int, str] | None = None) -> ReplayRun:
        """Replay steps ``first``..``last`` (positions, inclusive; default all) or only the step
        ``step_id``; ``controllers`` maps step ids, ``controllers_by_position`` step positions, to
        controllers for this run only."""
        check_id(demonstration_id, "demonstration")
        with self.database.read_session() as session:
            demonstration = session.get(Demonstration, demonstration_id)
            if demonstration is None:
                raise NotFound(f"demonstration {demonstration_id} does not exist")
            steps = [step_target(s) for s in demonstration.steps]
        if not steps:
            raise InvalidRequest(f"demonstration {demonstration_id} has no steps to replay")
        by_id = {s.step_id: s for s in steps}
        if step_id is not None:
            if step_id not in by_id:
                raise NotFound(f"step {step_id} is not part of demonstration {demonstration_id}")
            indices = [by_id[step_id].index]
        else:
            first = 0 if first is None else first
            last = len(steps) - 1 if last is None else last
            if not 0 <= first <= last < len(steps):
                raise InvalidRequest(f"step range {first}..{last} is outside the demonstration's "
                                     f"{len(steps)} steps (positions 0..{len(steps) - 1})")
            indices = list(range(first, last + 1))
        overrides = {}
        for sid, name in (controllers or {}).items():
            if sid not in by_id:
                raise InvalidRequest(f"controller override for step {sid}, which is not part of "
                                     f"demonstration {demonstration_id}")
            overrides[by_id[sid].index] = name
        for position, name in (controllers_by_position or {}).items():
            if not 0 <= position < len(steps):
                raise InvalidRequest(f"controller override for step position {position}, but demonstration "
                                     f"{demonstration_id} has positions 0..{len(steps) - 1}")
            if overrides.setdefault(position, name) != name:
                raise InvalidRequest(f"step position {position} is given two controllers, "
                                     f"{overrides[position]!r} by id and {name!r} by position")
        plan = ReplayPlan(demonstration_id, steps, indices, speed, overrides)

        with self.database.transaction() as session:
            row = ReplayRun(demonstration_id=demonstration_id, status="running", speed=speed,
                            step_indices=indices,
                            controller_overrides={str(k): v for k, v in overrides.items()}, results=[])
            session.add(row)
            session.flush()
            run_id = row.id
        try:
            self.engine.start(plan, run_id=run_id)
        except Exception as exc:
            with self.database.transaction() as session:
                refused = session.get(ReplayRun, run_id)
                refused.status, refused.error = "refused", str(exc)
                refused.finished_at = datetime.now(UTC)
            raise
        return self.get(run_id)

    # -- engine callbacks (the motion thread) ----------------------------------------------
    def current_controller(self, step: StepTarget) -> str | None:
        """The step's controller override as stored now (it may change during a run)."""
        if step.step_id is None:
            return step.controller
        with self.database.read_session() as session:
            row = session.get(Step, step.step_id)
            return row.controller if row is not None else step.controller

    def store(self, run: RunState) -> None:
        with self.database.transaction() as session:
            row = session.get(ReplayRun, run.run_id)
            if row is None:
                return
            row.status = run.status.value
            row.results = list(run.results)
            missed = [r["step_id"] for r in run.results
                      if r["action"] == "pick" and r["outcome"] == "missed" and r["step_id"] is not None]
            if missed:  # ask the operator for another example of the step (seed 001, section 6)
                session.execute(update(Step).where(Step.id.in_(missed), Step.wants_example.is_(False))
                                .values(wants_example=True))
            row.current_index = run.current_index
            row.error = run.error
            if run.finished_at is not None:
                row.finished_at = datetime.fromtimestamp(run.finished_at, UTC)

    # -- reading ---------------------------------------------------------------------------
    def get(self, run_id: int) -> ReplayRun:
        check_id(run_id, "replay")
        with self.database.read_session() as session:
            row = session.get(ReplayRun, run_id)
            if row is None:
                raise NotFound(f"replay {run_id} does not exist")
            return row

    def list(self, demonstration_id: int | None = None, offset: int = 0,
             limit: int = 50) -> tuple[list[ReplayRun], int]:
        with self.database.read_session() as session:
            query = select(ReplayRun)
            count = select(func.count(ReplayRun.id))
            if demonstration_id is not None:
                query = query.where(ReplayRun.demonstration_id == demonstration_id)
                count = count.where(ReplayRun.demonstration_id == demonstration_id)
            rows = session.scalars(query.order_by(ReplayRun.id.desc()).offset(offset).limit(limit)).all()
            return list(rows), session.scalar(count) or 0

    # -- control of the active run ---------------------------------------------------------
    def control(self, run_id: int, action: str) -> ReplayRun:
        active = self.engine.active
        if active is None or active.run_id != run_id or active.status.finished:
            self.get(run_id)  # 404 if it never existed
            raise Conflict(f"replay {run_id} is not running")
        getattr(self.engine, action)()
        return self.get(run_id)
