"""Concurrent edits of one demonstration keep its step order valid, on SQLite and PostgreSQL."""

from __future__ import annotations

import random
import threading
from collections import Counter

import numpy as np
from sqlalchemy import func, select

from server.db.database import Database
from server.db.models import Frame, Step
from server.errors import InvalidRequest, NotFound
from server.services import demonstrations as store
from sim_backend.kinematics import READY_POSE
from sim_backend.robot import Pose, RobotState

THREADS = 4
OPERATIONS = 25  # per thread
INITIAL_STEPS = 8


def snapshot(shade: int) -> store.Snapshot:
    state = RobotState(joint_positions=tuple(READY_POSE), gripper_width=0.08,
                       ee_pose=Pose((0.4, 0.0, 0.3), (1.0, 0.0, 0.0, 0.0)), holding_object=None,
                       moving=False, time=0.0)
    return store.Snapshot.of(state, np.full((8, 8, 3), shade, np.uint8))


def test_concurrent_inserts_moves_and_deletes_keep_positions_contiguous(database_url):
    db = Database.open(database_url)
    try:
        with db.session() as session:
            demo_id = store.create_demonstration(session, "busy").id
            for i in range(INITIAL_STEPS):
                store.add_step(session, demo_id, "move", snapshot(i % 3))
        done: Counter[str] = Counter()
        errors: list[BaseException] = []
        start = threading.Barrier(THREADS)

        def edit(seed: int) -> None:
            rng = random.Random(seed)
            try:
                with db.session() as session:
                    start.wait()
                    for _ in range(OPERATIONS):
                        ids = [s.id for s in store.get_demonstration(session, demo_id).steps]
                        kind = rng.choice(["insert", "insert", "move", "move", "delete"])
                        try:
                            # Positions and ids may be stale by now: others edit concurrently.
                            if kind == "insert":
                                store.add_step(session, demo_id, "move", snapshot(rng.randrange(3)),
                                               position=rng.randint(0, len(ids)))
                            elif kind == "move" and ids:
                                store.move_step(session, demo_id, rng.choice(ids), rng.randrange(len(ids)))
                            elif kind == "delete" and ids:
                                store.delete_step(session, demo_id, rng.choice(ids))
                            else:
                                continue
                        except (NotFound, InvalidRequest):
                            continue  # a step deleted meanwhile, a position no longer valid
                        done[kind] += 1
            except BaseException as exc:  # noqa: BLE001 - reported by the main thread
                errors.append(exc)

        threads = [threading.Thread(target=edit, args=(seed,)) for seed in range(THREADS)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(120)
        assert not errors, errors
        assert done["insert"] > 10 and done["move"] > 10 and done["delete"] > 3

        with db.transaction() as session:
            positions = session.scalars(select(Step.position).where(Step.demonstration_id == demo_id)
                                        .order_by(Step.position)).all()
            used_frames = set(session.scalars(select(Step.frame_id)))
            stored_frames = set(session.scalars(select(Frame.id)))
            frame_rows = session.scalar(select(func.count()).select_from(Frame))
        assert positions == list(range(INITIAL_STEPS + done["insert"] - done["delete"]))
        assert stored_frames == used_frames  # no orphans, nothing referenced missing
        assert frame_rows <= 3  # three distinct images, each stored once
    finally:
        db.dispose()
