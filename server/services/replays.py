"""Replays in the database: start a replay of stored steps, keep its ReplayRun row up to date,
list and read past runs, and close the runs of a server that died.

A run's row names its server (:func:`server_id`: host, process, tag) and carries a heartbeat,
written with every change and every :data:`HEARTBEAT_S` while the run is active. A run still
``running`` or ``paused`` whose server is gone (a process of this host that no longer exists, or a
heartbeat older than ``COBOT_REPLAY_STALE_AFTER_S``: a server elsewhere sharing the database) can
never finish; :meth:`ReplayService.close_interrupted` marks it ``interrupted``, keeping the step it
had reached (``current_index``) and its results. The server does so at start-up and then every
half stale time. The robot of a dead server is not moving (its motion thread died with it); a
restarted server starts with its robot stopped.
"""

from __future__ import annotations

import logging
import os
import socket
import uuid
from datetime import UTC, datetime, timedelta

from sqlalchemy import func, select, update

from server.controllers import StepTarget
from server.db.database import Database
from server.db.models import REPLAY_ACTIVE_STATUSES, Demonstration, ReplayRun, Step, as_utc
from server.errors import Conflict, InvalidRequest, NotFound, check_id
from server.services.replay import ReplayEngine, ReplayPlan
from server.services.replay import ReplayRun as RunState
from server.services.training_runs import database_now

log = logging.getLogger(__name__)

HEARTBEAT_S = 1.0
"""How often the server writes the heartbeat of its active replay (at least)."""
INTERRUPTED = "interrupted"


def server_id() -> str:
    """Who runs a replay: host, server process and a tag for this start."""
    return f"{socket.gethostname()}/{os.getpid()}/{uuid.uuid4().hex[:6]}"


def _process_gone(owner: str | None) -> bool:
    """Whether ``owner`` (a :func:`server_id`) was a process of this host that no longer exists."""
    host, _, rest = (owner or "").partition("/")
    pid = rest.partition("/")[0]
    if host != socket.gethostname() or not pid.isdigit():
        return False
    if int(pid) == os.getpid():
        return False  # this process: it knows its own runs (they are not lost)
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return True
    except PermissionError:  # someone else's process: alive
        return False
    return False


def step_target(step: Step) -> StepTarget:
    return StepTarget(index=step.position, action=step.action, ee_position=tuple(step.ee_position),
                      ee_orientation=tuple(step.ee_orientation), joint_positions=tuple(step.joint_positions),
                      gripper_width=step.gripper_width, controller=step.controller, step_id=step.id)


class ReplayService:
    def __init__(self, database: Database, engine: ReplayEngine, stale_after_s: float = 10.0) -> None:
        self.database = database
        self.engine = engine
        self.server_id = server_id()
        self.stale_after_s = stale_after_s
        """A run of another server whose heartbeat is older than this lost its server."""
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
                            server_id=self.server_id, heartbeat_at=database_now(session),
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
            if row.status == INTERRUPTED:  # closed by a server that took this one for dead
                log.warning("replay %d was closed as interrupted; its state is no longer stored", run.run_id)
                return
            row.status = run.status.value
            row.heartbeat_at = database_now(session)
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

    # -- servers that died ----------------------------------------------------------------
    def heartbeat(self) -> None:
        """Tell the other servers that this one still drives its active run. If one of them has
        closed it meanwhile (this server could not write its heartbeat for the stale time), the
        run is stopped here too: the row says the robot was left stopped."""
        active = self.engine.active
        if active is None or active.status.finished:
            return
        with self.database.transaction() as session:
            written = session.execute(update(ReplayRun).where(
                ReplayRun.id == active.run_id, ReplayRun.server_id == self.server_id,
                ReplayRun.status.in_(REPLAY_ACTIVE_STATUSES)).values(heartbeat_at=database_now(session)))
            closed = written.rowcount == 0 and session.scalar(
                select(ReplayRun.status).where(ReplayRun.id == active.run_id)) == INTERRUPTED
        if closed and not active.status.finished:
            log.warning("replay %d was closed as interrupted by another server: stopping it", active.run_id)
            self.engine.stop()

    def close_interrupted(self) -> list[int]:
        """Mark ``interrupted`` the active runs whose server died (see the module's docstring);
        their ids."""
        closed = []
        with self.database.transaction() as session:
            now = database_now(session)
            stale_before = now - timedelta(seconds=self.stale_after_s)
            rows = session.scalars(select(ReplayRun).where(
                ReplayRun.status.in_(REPLAY_ACTIVE_STATUSES),
                (ReplayRun.server_id != self.server_id) | ReplayRun.server_id.is_(None))
                .with_for_update()).all()
            for row in rows:
                stale = row.heartbeat_at is None or as_utc(row.heartbeat_at) < stale_before
                if not (stale or _process_gone(row.server_id)):
                    continue
                reached = ("before its first step" if row.current_index is None
                           else f"during step {row.current_index + 1}")
                row.status, row.finished_at = INTERRUPTED, now
                row.error = (f"the server running this replay stopped {reached} (it crashed, was killed, "
                             "or lost the database); the robot was left stopped")
                closed.append(row.id)
        if closed:
            log.warning("closed replays %s as interrupted: their server is gone", closed)
        return closed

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
