"""The training queue as the server wires it: a queue task trains its run in a process of its
own (so that the robot, the camera stream and the API of the process that runs the queue consumer
stay responsive while a model trains), and a reaper finds runs whose worker died. The two
composition roots (``server.main``, ``server.cli``) build both with :func:`training_queue` and
:class:`RunReaper` and hand them to ``workers.queue`` / ``workers.consumer`` as callables.

The parent hands the job to the child on its stdin (the database URL stays out of ``ps``). The
child dies with its parent (``PR_SET_PDEATHSIG``, and a parent check at every iteration), so a
killed worker leaves a run whose heartbeat goes stale, which is re-queued and resumes from its
checkpoint.

Usage (the child; the parent is :func:`train_in_child_process`)::

    echo '{"database_url": "...", "run_id": 1, "worker_id": "w", "stale_after_s": 30}' \\
        | python -m server.services.training_process
"""

from __future__ import annotations

import ctypes
import json
import logging
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from typing import Protocol

from server.db.database import Database
from server.db.engine import database_unavailable
from server.services.training_runs import mark_taken, release_run, requeue_lost_runs, requeue_stale_runs
from workers.consumer import ServiceUnavailable
from workers.queue import RELEASED, QueueSettings, TrainingQueue, create_huey

log = logging.getLogger(__name__)

PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):  # not Linux: the parent check below still stops training
        pass


class TrainingSettings(QueueSettings, Protocol):
    database_url: str
    training_stale_after_s: float
    training_nice: int


def worker_id() -> str:
    """Who trains a run: host, consumer process and a tag for this attempt."""
    return f"{socket.gethostname()}/{os.getpid()}/{uuid.uuid4().hex[:6]}"


def training_queue(settings: TrainingSettings) -> TrainingQueue:
    """The training queue of ``settings``, whose tasks train their run in a child process."""

    def run_task(run_id: int, stopping: threading.Event) -> str:
        return train_in_child_process(settings.database_url, run_id, worker_id(),
                                      settings.training_stale_after_s, stopping, settings.training_nice)

    return TrainingQueue(create_huey(settings), run_task)


class RunReaper:
    """The consumer's ``reap``: re-queue (in the database) the runs whose heartbeat is stale, and
    the queued runs whose task a worker took but never started; their ids, for the consumer to
    put on the queue again.

    After the database was unavailable (PostgreSQL restarting), every heartbeat is as old as the
    outage: for one stale time from the first round that reaches it again, runs are not re-queued
    as stale, which leaves live workers the time to write theirs (else a restart longer than the
    stale time would stop every training and resume it from its last checkpoint). A worker that
    died meanwhile is re-queued after that."""

    def __init__(self, database_url: str, stale_after_s: float) -> None:
        self.database_url = database_url
        self.stale_after_s = stale_after_s
        self.every_s = stale_after_s / 2
        """How often a consumer should reap (half the stale time)."""
        self._stale_grace_until = 0.0
        """Until then (``time.monotonic()``; ``inf`` while the database is unavailable to this
        reaper) no running run is taken for dead because of its heartbeat's age."""

    def __call__(self, pending: set[int]) -> list[int]:
        database = Database(self.database_url)
        try:
            with database.session() as session:
                in_grace = time.monotonic() < self._stale_grace_until
                ids = [] if in_grace else requeue_stale_runs(session, self.stale_after_s)
                ids += requeue_lost_runs(session, pending | set(ids), self.stale_after_s)
        except Exception as exc:
            if database_unavailable(exc):
                self._stale_grace_until = math.inf
                raise ServiceUnavailable(
                    f"the database is unavailable ({type(exc.orig or exc).__name__})") from exc
            raise
        finally:
            database.dispose()
        if self._stale_grace_until == math.inf:
            self._stale_grace_until = time.monotonic() + self.stale_after_s
            log.info("the database is back: runs are not re-queued as stale for %.1f s, while their "
                     "workers write their heartbeats again", self.stale_after_s)
        return ids


def train_in_child_process(database_url: str, run_id: int, worker_id: str, stale_after_s: float,
                           stopping: threading.Event | None = None, nice: int = 0) -> str:
    """Run ``execute_run`` in a child process, ``nice`` steps nicer than this one, and wait for
    it. If ``stopping`` is set meanwhile, end the child and give the run back to the queue:
    returns ``"released"`` then, else ``"exited <code>"``; ``"database unavailable"`` if the
    database cannot be reached to start (the run stays queued, and a reaper puts it on the queue
    again once the database is back)."""
    def with_session(call, *args):
        database = Database(database_url)
        try:
            with database.session() as session:
                return call(session, *args)
        finally:
            database.dispose()

    try:
        with_session(mark_taken, run_id)  # until the child claims the run, this says it is not lost
    except Exception as exc:
        if not database_unavailable(exc):
            raise
        log.warning("training run %d not started: the database is unavailable (%s); it stays queued",
                    run_id, type(exc.orig).__name__)
        return "database unavailable"
    job = json.dumps({"database_url": database_url, "run_id": run_id, "worker_id": worker_id,
                      "stale_after_s": stale_after_s, "nice": nice, "parent_pid": os.getpid()})
    child = subprocess.Popen([sys.executable, "-m", "server.services.training_process"],
                             stdin=subprocess.PIPE)
    try:
        child.stdin.write(job.encode())
        child.stdin.close()
        while True:
            try:
                code = child.wait(timeout=0.2)
                break
            except subprocess.TimeoutExpired:
                if stopping is not None and stopping.is_set():
                    child.terminate()
                    child.wait(timeout=10)
                    released = with_session(release_run, run_id, worker_id)
                    log.info("training run %d given back to the queue (consumer stopping)", run_id)
                    return RELEASED if released else "stopped"
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    if code != 0:
        log.error("the training process of run %d exited with %d", run_id, code)
    return f"exited {code}"


def main() -> int:
    _die_with_parent()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    job = json.loads(sys.stdin.read())
    # A parent that died before the line above armed PR_SET_PDEATHSIG left this process to
    # another parent: then the run is not ours to train (the worker that took it is gone, and
    # the run goes back to the queue as lost).
    parent = int(job.get("parent_pid", os.getppid()))
    if os.getppid() != parent:
        log.warning("training run %s: the worker that started this process is gone", job["run_id"])
        return 0
    if job.get("nice"):
        # Training takes every core it is given; the camera renderer, the physics thread and the
        # API of a `cobot serve` beside it must come first (measured by `cobot bench camera`).
        os.nice(int(job["nice"]))
    from server.services.training_runs import execute_run

    status = execute_run(job["database_url"], int(job["run_id"]), job["worker_id"],
                         float(job["stale_after_s"]), abandon=lambda: os.getppid() != parent)
    log.info("training run %s: %s", job["run_id"], status)
    return 0


if __name__ == "__main__":
    sys.exit(main())
