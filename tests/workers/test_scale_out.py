"""The scaled-out deployment end to end: PostgreSQL, Redis, a ``cobot serve`` that trains nothing
itself and two ``cobot worker`` processes. Two runs train at once on different workers; one worker
is killed and its run resumes on the other from its checkpoint; the server restarts meanwhile,
and nothing is lost."""

from __future__ import annotations

import contextlib

import httpx
import pytest

from server.db.database import Database
from server.process import WorkerProcess

pytestmark = pytest.mark.slow

ITERATIONS = 200
CONFIG = {"iterations": ITERATIONS, "batch_size": 16, "checkpoint_every": 20, "eval_samples": 32,
          "threads": 1}
"""Long enough (tens of seconds on two shared cores) to kill a worker and restart the server
while it trains."""


def _record_pick(api: httpx.Client, name: str) -> tuple[int, int]:
    """A demonstration of a hover (move) step and a pick step: (its id, the pick step's id)."""
    demonstration = api.post("/api/demonstrations", json={"name": name}).json()
    steps = [api.post(f"/api/demonstrations/{demonstration['id']}/steps", json={"action": action})
             for action in ("move", "pick")]
    assert [s.status_code for s in steps] == [201, 201], [s.text for s in steps]
    return demonstration["id"], steps[1].json()["id"]


def _owner(run, workers: list[WorkerProcess]) -> WorkerProcess:
    """The worker that trains ``run`` (its worker id is host/pid/attempt)."""
    owners = [w for w in workers if run.worker_id is not None and run.worker_id.split("/")[1] == str(w.pid)]
    assert len(owners) == 1, (f"run {run.id} is trained by {run.worker_id!r}, "
                              f"none of {[w.pid for w in workers]}")
    return owners[0]


@pytest.mark.timeout(600)  # a few minutes where the two cores are shared with other work
def test_runs_train_in_parallel_and_survive_a_killed_worker_and_a_server_restart(
        postgres_url, redis_url, redis_queue_name, live_server_factory, wait_for_run):
    # (The database is asked for first, so that it is dropped after the servers have stopped.)
    env = {"COBOT_DATABASE_URL": postgres_url, "COBOT_REDIS_URL": redis_url,
           "COBOT_QUEUE_NAME": redis_queue_name, "COBOT_EMBEDDED_WORKER": "false",
           "COBOT_TRAINING_STALE_AFTER_S": "5"}
    with contextlib.ExitStack() as cleanup:
        workers = [WorkerProcess(env).start() for _ in range(2)]  # they start while the server does
        for worker in workers:
            cleanup.callback(worker.stop)
        server = live_server_factory(**env)
        database = Database(postgres_url)
        cleanup.callback(database.dispose)

        with httpx.Client(base_url=server.url, timeout=60) as api:
            recorded = [_record_pick(api, name) for name in ("first", "second")]
            demonstrations = [api.get(f"/api/demonstrations/{d}").json() for d, _ in recorded]
            queued = [api.post(f"/api/demonstrations/{d}/steps/{pick}/train", json={"config": CONFIG})
                      for d, pick in recorded]
        assert [r.status_code for r in queued] == [202, 202], [r.text for r in queued]
        first, second = (r.json()["id"] for r in queued)

        # Both train at once, each on a worker of its own (the server trains nothing).
        for run_id in (first, second):
            wait_for_run(database, run_id, lambda r: r.status == "running" and r.iteration > 0)
        at_once = [wait_for_run(database, run_id, lambda r: True) for run_id in (first, second)]
        assert [r.status for r in at_once] == ["running", "running"]
        victim, survivor = _owner(at_once[0], workers), _owner(at_once[1], workers)
        assert victim is not survivor

        # Kill the first run's worker once the run has a checkpoint.
        checkpointed = wait_for_run(database, first, lambda r: (r.checkpoint_iteration or 0) >= 20)
        victim.kill()
        killed = wait_for_run(database, first, lambda r: True)
        assert killed.status == "running" and killed.iteration < ITERATIONS

        # Restart the server while the second run trains (and the first waits to be resumed).
        assert wait_for_run(database, second, lambda r: True).status == "running"
        server.stop()
        server = live_server_factory(**env)
        with httpx.Client(base_url=server.url, timeout=60) as api:
            assert [api.get(f"/api/demonstrations/{d}").json() for d, _ in recorded] == demonstrations
            for demonstration in demonstrations:
                for step in demonstration["steps"]:
                    if step["frame_url"]:
                        assert api.get(step["frame_url"]).status_code == 200

        done = [wait_for_run(database, run_id, lambda r: r.status not in ("queued", "running"), timeout=240)
                for run_id in (first, second)]
        assert [r.status for r in done] == ["succeeded", "succeeded"], [r.error for r in done]
        assert all(r.iteration == ITERATIONS and len(r.loss_curve) == ITERATIONS for r in done)
        assert _owner(done[1], [survivor]) is survivor
        # The killed worker's run went on on the other worker, from its checkpoint.
        assert _owner(done[0], [survivor]) is survivor
        resumed_at = ITERATIONS - int(done[0].metrics["train_iterations"])
        assert resumed_at >= checkpointed.checkpoint_iteration > 0
        before = checkpointed.checkpoint_iteration
        assert done[0].loss_curve[:before] == checkpointed.loss_curve[:before]

        with httpx.Client(base_url=server.url, timeout=60) as api:
            listed = api.get("/api/training-runs").json()
            assert {r["id"]: r["status"] for r in listed["items"]} == {first: "succeeded",
                                                                       second: "succeeded"}
            assert [api.get(f"/api/demonstrations/{d}").json() for d, _ in recorded] == demonstrations
