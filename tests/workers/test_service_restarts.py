"""Faults of the services the scaled-out deployment runs on, injected for real: the Redis of the
task queue killed (SIGKILL, no persistence: it comes back empty), and PostgreSQL stopped and
started again, then its postmaster killed (SIGKILL), each while a run trains on a ``cobot
worker`` and the API is in use. Nothing is
lost: every run trains to the end, every acknowledged write is there, the server and the worker
reconnect by themselves, and meanwhile the API answers what it can and says what it cannot.

The Redis and PostgreSQL here are private ones on ports of their own (tests/workers/conftest.py):
the machine's shared servers are never touched. What these tests measure is printed (``-s``) and
written up in docs/benchmarks.md ("Faults")."""

from __future__ import annotations

import contextlib
import time

import httpx
import pytest

from server.db.database import Database
from server.process import WorkerProcess
from workers.graspnet import GraspNet, state_dict_from_bytes

pytestmark = pytest.mark.slow

ITERATIONS = 400
CONFIG = {"iterations": ITERATIONS, "batch_size": 16, "checkpoint_every": 20, "eval_samples": 32,
          "threads": 1}
"""Long enough (10 to 30 s on two shared cores) to take a service away while it trains."""
TINY = {"iterations": 20, "batch_size": 16, "checkpoint_every": 10, "eval_samples": 32, "threads": 1}
STALE_AFTER_S = 3.0
OUTAGE_S = 2 * STALE_AFTER_S
"""How long a service stays away: longer than a heartbeat may be missed, so the reaper's rounds
fail meanwhile and the runs' heartbeats go stale."""
ACTIVE = ("queued", "running")


def _record_pick(api: httpx.Client, name: str) -> tuple[int, int]:
    """A demonstration of a hover (move) step and a pick step: (its id, the pick step's id)."""
    demonstration = api.post("/api/demonstrations", json={"name": name})
    assert demonstration.status_code == 201, demonstration.text
    demo_id = demonstration.json()["id"]
    steps = [api.post(f"/api/demonstrations/{demo_id}/steps", json={"action": action})
             for action in ("move", "pick")]
    assert [s.status_code for s in steps] == [201, 201], [s.text for s in steps]
    return demo_id, steps[1].json()["id"]


def _train(api: httpx.Client, demo_id: int, step_id: int, config: dict) -> httpx.Response:
    return api.post(f"/api/demonstrations/{demo_id}/steps/{step_id}/train", json={"config": config})


def _until(what: str, check, timeout: float, every: float = 0.1):
    """Poll ``check()`` until it returns something truthy; AssertionError after ``timeout``."""
    deadline = time.monotonic() + timeout
    while True:
        value = check()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not after {timeout:.0f} s")
        time.sleep(every)


def _resumed_at(run) -> int:
    """The iteration a succeeded run last started training from (0: from scratch)."""
    return run.total_iterations - int(run.metrics["train_iterations"])


def _loadable(run) -> None:
    GraspNet().load_state_dict(state_dict_from_bytes(run.checkpoint))


@pytest.mark.timeout(420)
def test_a_redis_restart_mid_training_loses_no_run(postgres_url, private_redis, live_server_factory,
                                                    wait_for_run):
    env = {"COBOT_DATABASE_URL": postgres_url, "COBOT_REDIS_URL": private_redis.url,
           "COBOT_QUEUE_NAME": "cobot-fault", "COBOT_EMBEDDED_WORKER": "false",
           "COBOT_TRAINING_WORKERS": "2", "COBOT_TRAINING_STALE_AFTER_S": str(STALE_AFTER_S)}
    with contextlib.ExitStack() as cleanup:
        worker = WorkerProcess(env).start()
        cleanup.callback(worker.stop)
        server = live_server_factory(**env)
        database = Database(postgres_url)
        cleanup.callback(database.dispose)
        api = cleanup.enter_context(httpx.Client(base_url=server.url, timeout=60))

        (demo_a, pick_a), (demo_b, pick_b) = _record_pick(api, "a"), _record_pick(api, "b")
        queued = _train(api, demo_a, pick_a, CONFIG)
        assert queued.status_code == 202, queued.text
        first = queued.json()["id"]
        at_kill = wait_for_run(database, first, lambda r: r.status == "running" and r.iteration > 0)

        private_redis.kill()
        killed = time.monotonic()
        # The API answers everything that needs no queue, and takes a training on trust: the
        # run's row is the truth, and the reaper puts it on the queue once Redis is back.
        assert api.get("/api/robot/state").status_code == 200
        assert api.get("/api/demonstrations").status_code == 200
        assert api.get(f"/api/demonstrations/{demo_b}").status_code == 200
        during = _train(api, demo_b, pick_b, CONFIG)
        assert during.status_code == 202, during.text
        assert during.json()["status"] == "queued"
        second = during.json()["id"]
        assert api.get(f"/api/training-runs/{second}").json()["status"] == "queued"
        time.sleep(OUTAGE_S)  # the worker's queue reads and reaper rounds fail meanwhile
        at_restart = wait_for_run(database, first, lambda r: True)
        # Training needs the database only, not Redis: the first run went on meanwhile.
        assert at_restart.status in ("running", "succeeded") and at_restart.iteration > at_kill.iteration
        assert wait_for_run(database, second, lambda r: True).status == "queued"
        assert worker.process.poll() is None

        private_redis.start()  # empty: the second run's task never reached it
        restarted = time.monotonic()
        # A worker takes its task (marks the queued row) once the reaper has put it on the queue.
        wait_for_run(database, second, lambda r: r.status != "queued" or r.heartbeat_at is not None,
                     timeout=60)
        second_taken = time.monotonic() - restarted
        wait_for_run(database, second, lambda r: r.status != "queued", timeout=60)
        second_claimed = time.monotonic() - restarted

        done = [wait_for_run(database, run_id, lambda r: r.status not in ACTIVE, timeout=240)
                for run_id in (first, second)]
        assert [r.status for r in done] == ["succeeded", "succeeded"], [r.error for r in done]
        assert all(r.iteration == ITERATIONS and len(r.loss_curve) == ITERATIONS for r in done)
        for run in done:
            _loadable(run)

        # The server puts tasks on the restarted Redis by itself: a run queued now trains at once.
        after = _train(api, demo_a, pick_a, TINY)
        assert after.status_code == 202, after.text
        third = wait_for_run(database, after.json()["id"], lambda r: r.status not in ACTIVE, timeout=120)
        assert third.status == "succeeded", third.error
        assert f"training run {third.id} is queued, but its task could not be put" not in server.log()
        assert f"training run {second} is queued, but its task could not be put" in server.log()
        assert worker.process.poll() is None  # the worker lived through it all
        assert "Exception in ASGI application" not in server.log()  # no 500 at any time
        listed = api.get("/api/training-runs").json()
        assert {r["id"]: r["status"] for r in listed["items"]} == {
            first: "succeeded", second: "succeeded", third.id: "succeeded"}
        print(f"\nredis restart: down {restarted - killed:.1f} s; run {first} trained through it "
              f"(iteration {at_kill.iteration} at the kill, {at_restart.iteration} at the restart, "
              f"{'resumed at ' + str(_resumed_at(done[0])) if _resumed_at(done[0]) else 'never resumed'}); "
              f"run {second}, queued while Redis was down: its task taken by the worker "
              f"{second_taken:.1f} s after Redis was back, the run claimed (training) after "
              f"{second_claimed:.1f} s")


@pytest.mark.timeout(420)
def test_a_postgres_restart_mid_training_loses_nothing(private_postgres, private_redis, live_server_factory,
                                                       wait_for_run):
    env = {"COBOT_DATABASE_URL": private_postgres.url, "COBOT_REDIS_URL": private_redis.url,
           "COBOT_QUEUE_NAME": "cobot-fault", "COBOT_EMBEDDED_WORKER": "false",
           "COBOT_TRAINING_STALE_AFTER_S": str(STALE_AFTER_S)}
    with contextlib.ExitStack() as cleanup:
        worker = WorkerProcess(env).start()
        cleanup.callback(worker.stop)
        server = live_server_factory(**env)
        database = Database(private_postgres.url)
        cleanup.callback(database.dispose)
        api = cleanup.enter_context(httpx.Client(base_url=server.url, timeout=60))

        demo, pick = _record_pick(api, "before the restart")
        acknowledged = api.get(f"/api/demonstrations/{demo}").json()
        queued = _train(api, demo, pick, CONFIG)
        assert queued.status_code == 202, queued.text
        run_id = queued.json()["id"]
        checkpointed = wait_for_run(database, run_id, lambda r: (r.checkpoint_iteration or 0) >= 20)

        private_postgres.stop("fast")
        stopped = time.monotonic()
        answers: dict[str, set[int]] = {}
        details: set[str] = set()
        sent = 0
        while time.monotonic() - stopped < OUTAGE_S:
            for name, request in {
                "list": lambda: api.get("/api/demonstrations"),
                "get": lambda: api.get(f"/api/demonstrations/{demo}"),
                "record": lambda: api.post(f"/api/demonstrations/{demo}/steps", json={"action": "move"}),
                "run": lambda: api.get(f"/api/training-runs/{run_id}"),
                "train": lambda: _train(api, demo, pick, TINY),
            }.items():
                response = request()
                sent += 1
                answers.setdefault(name, set()).add(response.status_code)
                if response.status_code == 503:
                    details.add(response.json()["detail"])
                    assert response.headers.get("retry-after"), response.headers
            assert api.get("/api/robot/state").status_code == 200  # the robot needs no database
            assert api.get("/api/health").status_code == 200
            time.sleep(0.3)
        assert answers == {name: {503} for name in answers}, answers
        assert len(details) == 1 and "database" in details.pop()
        assert worker.process.poll() is None

        private_postgres.start()
        started = time.monotonic()
        _until("the API reads the database again",
               lambda: api.get("/api/demonstrations").status_code == 200, timeout=30)
        recovered = time.monotonic() - started
        assert api.get(f"/api/demonstrations/{demo}").json() == acknowledged  # nothing recorded is lost

        done = wait_for_run(database, run_id, lambda r: r.status not in ACTIVE, timeout=240)
        assert done.status == "succeeded", done.error
        assert done.iteration == ITERATIONS and len(done.loss_curve) == ITERATIONS
        _loadable(done)
        resumed_at = _resumed_at(done)
        assert resumed_at == 0 or resumed_at >= checkpointed.checkpoint_iteration
        assert done.loss_curve[:checkpointed.checkpoint_iteration] == \
            checkpointed.loss_curve[:checkpointed.checkpoint_iteration]

        # A crash this time: SIGKILL of the postmaster right after an acknowledged write (no
        # shutdown checkpoint: PostgreSQL replays its WAL at the next start).
        recorded = api.post(f"/api/demonstrations/{demo}/steps", json={"action": "place"})
        assert recorded.status_code == 201, recorded.text
        acknowledged = api.get(f"/api/demonstrations/{demo}").json()
        private_postgres.kill()
        killed = time.monotonic()
        assert api.get(f"/api/demonstrations/{demo}").status_code == 503
        private_postgres.start()
        _until("the API reads the database again after a crash",
               lambda: api.get(f"/api/demonstrations/{demo}").status_code == 200, timeout=30)
        crash_recovered = time.monotonic() - killed
        assert api.get(f"/api/demonstrations/{demo}").json() == acknowledged
        after = _train(api, demo, pick, TINY)
        assert after.status_code == 202, after.text
        assert wait_for_run(database, after.json()["id"], lambda r: r.status not in ACTIVE,
                            timeout=120).status == "succeeded"
        assert worker.process.poll() is None  # the worker lived through it all
        assert "Exception in ASGI application" not in server.log()  # no 500 at any time
        print(f"\npostgres restart: down {started - stopped:.1f} s, all {sent} database requests "
              f"answered 503 ({sorted(answers)}); API back {recovered:.1f} s after the start; run "
              f"{run_id} (checkpoint at {checkpointed.checkpoint_iteration} before the stop) "
              f"{'resumed from its checkpoint at ' + str(resumed_at) if resumed_at else 'trained on'}; "
              f"postmaster SIGKILL: API back {crash_recovered:.1f} s after the kill (start included)")
