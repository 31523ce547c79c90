"""Training in a process of its own, so that the robot, the camera stream and the API of the
process that runs the queue consumer stay responsive while a model trains.

The parent hands the job to the child on its stdin (the database URL stays out of ``ps``). The
child dies with its parent (``PR_SET_PDEATHSIG``, and a parent check at every iteration), so a
killed worker leaves a run whose heartbeat goes stale, which is re-queued and resumes from its
checkpoint.

Usage (the child; the parent is :func:`train_in_child_process`)::

    echo '{"database_url": "...", "run_id": 1, "worker_id": "w", "stale_after_s": 30}' \\
        | python -m workers.process
"""

from __future__ import annotations

import ctypes
import json
import logging
import os
import signal
import subprocess
import sys
import threading

log = logging.getLogger(__name__)

PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):  # not Linux: the parent check below still stops training
        pass


def train_in_child_process(database_url: str, run_id: int, worker_id: str, stale_after_s: float,
                           stopping: threading.Event | None = None, nice: int = 0) -> str:
    """Run ``execute_run`` in a child process, ``nice`` steps nicer than this one, and wait for
    it. If ``stopping`` is set meanwhile, end the child and give the run back to the queue:
    returns ``"released"`` then, else ``"exited <code>"``; ``"database unavailable"`` if the
    database cannot be reached to start (the run stays queued, and a reaper puts it on the queue
    again once the database is back)."""
    from server.db.database import Database
    from server.db.engine import database_unavailable
    from workers.runs import mark_taken, release_run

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
    child = subprocess.Popen([sys.executable, "-m", "workers.process"], stdin=subprocess.PIPE)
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
                    return "released" if released else "stopped"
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
    from workers.runs import execute_run

    status = execute_run(job["database_url"], int(job["run_id"]), job["worker_id"],
                         float(job["stale_after_s"]), abandon=lambda: os.getppid() != parent)
    log.info("training run %s: %s", job["run_id"], status)
    return 0


if __name__ == "__main__":
    sys.exit(main())
