"""The demonstration store (server/services/demonstrations.py) on SQLite and on PostgreSQL:
step order, cascades, frame sharing and clean-up, refusals that write nothing."""

from __future__ import annotations

import time

import numpy as np
import pytest
from sqlalchemy import event, func, select

from server.db.database import Database
from server.db.models import Demonstration, Example, Frame, Step
from server.errors import InvalidRequest, NotFound
from server.services import demonstrations as store
from sim_backend.kinematics import READY_POSE
from sim_backend.robot import Pose, RobotState

DOWN = (1.0, 0.0, 0.0, 0.0)


@pytest.fixture
def db(database_url):
    database = Database.open(database_url)
    try:
        yield database
    finally:
        database.dispose()


@pytest.fixture
def session(db):
    with db.session() as s:
        yield s


def snapshot(shade: int | None = 0, x: float = 0.4, width: float = 0.08) -> store.Snapshot:
    """A robot snapshot whose frame is a small image of one grey level (None: no frame)."""
    state = RobotState(joint_positions=tuple(READY_POSE), gripper_width=width,
                       ee_pose=Pose((x, 0.0, 0.3), DOWN), holding_object=None, moving=False, time=0.0)
    rgb = None if shade is None else np.full((12, 16, 3), shade, np.uint8)
    return store.Snapshot.of(state, rgb)


def order(session, demonstration_id: int) -> list[tuple[int, str]]:
    """(step id, action) in order; checks that positions are exactly 0..n-1."""
    steps = store.get_demonstration(session, demonstration_id).steps
    assert [s.position for s in steps] == list(range(len(steps)))
    return [(s.id, s.action) for s in steps]


def count(db, model) -> int:
    with db.transaction() as s:
        return s.scalar(select(func.count()).select_from(model))


def new_demo(session, steps: int = 0, name: str = "demo") -> tuple[int, list[int]]:
    demo = store.create_demonstration(session, name)
    ids = [store.add_step(session, demo.id, "move", snapshot(i)).id for i in range(steps)]
    return demo.id, ids


# -- demonstrations ---------------------------------------------------------------------------


def test_list_is_newest_first_with_step_counts_and_pages(session):
    ids = [new_demo(session, steps=i, name=f"d{i}")[0] for i in range(5)]
    page = store.list_demonstrations(session, offset=0, limit=3)
    assert page.total == 5
    assert [s.demonstration.id for s in page.items] == ids[::-1][:3]
    assert [s.step_count for s in page.items] == [4, 3, 2]
    rest = store.list_demonstrations(session, offset=3, limit=3)
    assert [(s.demonstration.name, s.step_count) for s in rest.items] == [("d1", 1), ("d0", 0)]


def test_listing_1000_demonstrations_is_two_queries_and_fast(db, session):
    with db.transaction() as s:
        s.add_all(Demonstration(name=f"d{i}") for i in range(1000))
    first, _ = new_demo(session, steps=3, name="newest")
    statements = []
    listener = lambda *args: statements.append(args[2])  # noqa: E731
    event.listen(db.engine, "before_cursor_execute", listener)
    try:
        start = time.perf_counter()
        page = store.list_demonstrations(session, offset=0, limit=200)
        elapsed = time.perf_counter() - start
    finally:
        event.remove(db.engine, "before_cursor_execute", listener)
    assert page.total == 1001 and len(page.items) == 200
    assert (page.items[0].demonstration.id, page.items[0].step_count) == (first, 3)
    assert len([s for s in statements if s.lstrip().upper().startswith("SELECT")]) == 2
    assert elapsed < 0.5


def test_update_renames_and_describes_and_unknown_id_is_not_found(session):
    demo_id, _ = new_demo(session)
    store.update_demonstration(session, demo_id, description="pick the duck")
    store.update_demonstration(session, demo_id, name="duck")
    detail = store.get_demonstration(session, demo_id)
    assert (detail.demonstration.name, detail.demonstration.description) == ("duck", "pick the duck")
    for call in (lambda: store.get_demonstration(session, demo_id + 1),
                 lambda: store.update_demonstration(session, 10**12, name="x"),
                 lambda: store.delete_demonstration(session, 0)):
        with pytest.raises(NotFound, match="demonstration"):
            call()


def test_duplicate_copies_steps_and_examples_and_shares_frames(db, session):
    demo_id, (move_id,) = new_demo(session, steps=1)
    pick = store.add_step(session, demo_id, "pick", snapshot(50), controller="smart_grasp")
    store.add_example(session, demo_id, pick.id, snapshot(60))
    frames_before = count(db, Frame)

    copy = store.duplicate_demonstration(session, demo_id)
    assert copy.demonstration.id != demo_id and copy.demonstration.name == "demo (copy)"
    original = store.get_demonstration(session, demo_id)
    fields = lambda s: (s.position, s.action, s.controller, s.ee_position, s.ee_orientation,  # noqa: E731
                        s.joint_positions, s.gripper_width, s.frame_id)
    assert [fields(s) for s in copy.steps] == [fields(s) for s in original.steps]
    assert not {s.id for s in copy.steps} & {move_id, pick.id}
    copied_pick = copy.steps[1]
    assert copy.example_counts == {copied_pick.id: 1}
    [example] = store.list_examples(session, copy.demonstration.id, copied_pick.id)
    assert example.frame_id == store.list_examples(session, demo_id, pick.id)[0].frame_id
    assert count(db, Frame) == frames_before  # shared by id, not copied


def test_delete_cascades_and_deletes_only_the_frames_nothing_else_uses(db, session):
    demo_id, _ = new_demo(session, steps=2)
    pick = store.add_step(session, demo_id, "pick", snapshot(50))
    store.add_example(session, demo_id, pick.id, snapshot(60))
    other_id, _ = new_demo(session, name="other")
    store.add_step(session, other_id, "move", snapshot(1))  # same image as a step of demo: one frame
    assert count(db, Frame) == 4

    store.delete_demonstration(session, demo_id)
    assert count(db, Frame) == 1  # the one the other demonstration still uses
    assert count(db, Step) == 1 and count(db, Example) == 0
    with pytest.raises(NotFound):
        store.get_demonstration(session, demo_id)
    store.delete_demonstration(session, other_id)
    assert count(db, Frame) == 0


# -- steps ------------------------------------------------------------------------------------


def test_add_appends_or_inserts_shifting_the_later_steps(session):
    demo_id, (a, b, c) = new_demo(session, steps=3)
    d = store.add_step(session, demo_id, "move", snapshot(None), position=0).id
    e = store.add_step(session, demo_id, "pick", snapshot(None), position=2).id
    f = store.add_step(session, demo_id, "place", snapshot(None), position=5).id
    assert order(session, demo_id) == [(d, "move"), (a, "move"), (e, "pick"), (b, "move"),
                                       (c, "move"), (f, "place")]


def test_insert_outside_0_to_n_is_refused(session):
    demo_id, ids = new_demo(session, steps=3)
    for position in (-1, 4, 10**9):
        with pytest.raises(InvalidRequest, match="out of range.*0 to 3"):
            store.add_step(session, demo_id, "move", snapshot(9), position=position)
    assert [i for i, _ in order(session, demo_id)] == ids


def test_pick_first_is_refused_and_writes_nothing(db, session):
    demo_id, _ = new_demo(session)
    with pytest.raises(InvalidRequest, match="hover 'move'"):
        store.add_step(session, demo_id, "pick", snapshot(9))
    demo2, _ = new_demo(session, steps=1)
    with pytest.raises(InvalidRequest, match="hover 'move'"):
        store.add_step(session, demo2, "pick", snapshot(10), position=0)
    assert count(db, Frame) == 1 and count(db, Step) == 1


def test_bad_controller_or_action_is_refused(session):
    demo_id, _ = new_demo(session, steps=1)
    for controller, action, words in [("teleport", "move", "unknown controller"),
                                      ("smart_grasp", "move", "pick steps"),
                                      ("", "place", "unknown controller"),
                                      (None, "grab", "action must be")]:
        with pytest.raises(InvalidRequest, match=words):
            store.add_step(session, demo_id, action, snapshot(3), controller=controller)
    assert len(order(session, demo_id)) == 1


def test_move_forward_and_back_keeps_positions_contiguous(session):
    demo_id, (a, b, c, d, e) = new_demo(session, steps=5)
    store.move_step(session, demo_id, a, 3)
    assert [i for i, _ in order(session, demo_id)] == [b, c, d, a, e]
    detail = store.move_step(session, demo_id, e, 0)
    assert [s.id for s in detail.steps] == [e, b, c, d, a]
    assert [s.position for s in detail.steps] == [0, 1, 2, 3, 4]
    store.move_step(session, demo_id, c, 2)  # where it already is
    assert [i for i, _ in order(session, demo_id)] == [e, b, c, d, a]
    with pytest.raises(InvalidRequest, match="0 to 4"):
        store.move_step(session, demo_id, c, 5)


def test_delete_step_closes_the_gap_and_deletes_its_unshared_frames(db, session):
    demo_id, (a, b, c) = new_demo(session, steps=3)
    pick = store.add_step(session, demo_id, "pick", snapshot(50), position=2)
    store.add_example(session, demo_id, pick.id, snapshot(60))
    store.add_example(session, demo_id, pick.id, snapshot(0))  # the same image as step a's frame
    assert count(db, Frame) == 5

    store.delete_step(session, demo_id, pick.id)
    assert [i for i, _ in order(session, demo_id)] == [a, b, c]
    assert count(db, Example) == 0
    assert count(db, Frame) == 3  # the pick's own frame and its other example are gone

    store.delete_step(session, demo_id, a)
    assert [i for i, _ in order(session, demo_id)] == [b, c]
    assert count(db, Frame) == 2


def test_edits_that_would_put_a_pick_first_are_refused(session):
    demo_id, (hover, last) = new_demo(session, steps=2)
    pick = store.add_step(session, demo_id, "pick", snapshot(9), position=1).id
    with pytest.raises(InvalidRequest, match="first step"):
        store.delete_step(session, demo_id, hover)
    with pytest.raises(InvalidRequest, match="first step"):
        store.move_step(session, demo_id, pick, 0)
    with pytest.raises(InvalidRequest, match="first step"):
        store.update_step(session, demo_id, hover, {"action": "pick"})
    assert order(session, demo_id) == [(hover, "move"), (pick, "pick"), (last, "move")]


def test_steps_and_examples_of_another_demonstration_are_not_found(session):
    demo_id, (a,) = new_demo(session, steps=1)
    pick = store.add_step(session, demo_id, "pick", snapshot(9))
    example = store.add_example(session, demo_id, pick.id, snapshot(8))
    other_id, (b,) = new_demo(session, steps=1, name="other")
    with pytest.raises(NotFound, match=f"step {a} does not exist in demonstration {other_id}"):
        store.move_step(session, other_id, a, 0)
    with pytest.raises(NotFound):
        store.delete_step(session, other_id, pick.id)
    with pytest.raises(NotFound):
        store.update_step(session, demo_id, b, {"controller": "joint"})
    with pytest.raises(NotFound, match=f"example {example.id}"):
        store.delete_example(session, demo_id, a, example.id)
    with pytest.raises(NotFound, match="step 2147483648"):
        store.get_step(session, demo_id, 2**31)
    assert len(order(session, demo_id)) == 2 and len(order(session, other_id)) == 1


def test_update_step_stores_pose_and_joints_given_together_normalized(session):
    demo_id, (a,) = new_demo(session, steps=1)
    joints = [0.1, -0.5, 0.0, -2.0, 0.0, 1.6, 0.7]
    q = np.array([1.0, 0.0005, 0.0, 0.0])
    store.update_step(session, demo_id, a, {"ee_position": [0.5, 0.1, 0.2], "ee_orientation": q.tolist(),
                                            "joint_positions": joints, "controller": "cartesian"})
    step, _ = store.get_step(session, demo_id, a)
    assert step.ee_position == [0.5, 0.1, 0.2] and step.joint_positions == joints
    assert step.ee_orientation == pytest.approx((q / np.linalg.norm(q)).tolist())
    assert step.controller == "cartesian"
    store.update_step(session, demo_id, a, {"controller": None})
    assert store.get_step(session, demo_id, a)[0].controller is None


INVALID_STEP_UPDATES = [
    ({"ee_orientation": [1.0, 0.0, 0.0, 0.1]}, "unit quaternion"),
    ({"ee_position": [0.5, 0.0, -0.1], "joint_positions": list(READY_POSE)}, "workspace"),
    ({"ee_position": [0.5, float("nan"), 0.2], "joint_positions": list(READY_POSE)}, "finite"),
    ({"joint_positions": [0, 0, 0, 0.5, 0, 1.6, 0], "ee_position": [0.4, 0, 0.3]}, "joint 4"),
    ({"action": "grab"}, "action must be"),
    ({"controller": "smart_grasp"}, "pick steps"),
    ({"frame_id": 1}, "cannot change frame_id"),
]


def test_invalid_step_updates_are_refused_and_change_nothing(session):
    demo_id, (a,) = new_demo(session, steps=1)
    before = store.get_step(session, demo_id, a)[0]
    for changes, words in INVALID_STEP_UPDATES:
        with pytest.raises(InvalidRequest, match=words):
            store.update_step(session, demo_id, a, changes)
    after = store.get_step(session, demo_id, a)[0]
    assert (after.ee_position, after.ee_orientation, after.joint_positions, after.action, after.controller,
            after.updated_at) == (before.ee_position, before.ee_orientation, before.joint_positions,
                                  before.action, before.controller, before.updated_at)


def test_a_pick_with_examples_cannot_become_another_action(session):
    demo_id, _ = new_demo(session, steps=1)
    pick = store.add_step(session, demo_id, "pick", snapshot(9), controller="smart_grasp")
    store.add_example(session, demo_id, pick.id, snapshot(8))
    with pytest.raises(InvalidRequest, match="1 extra examples"):
        store.update_step(session, demo_id, pick.id, {"action": "move", "controller": None})
    assert store.get_step(session, demo_id, pick.id)[0].action == "pick"


def test_rerecord_replaces_pose_and_frame_and_drops_the_old_frame(db, session):
    demo_id, (a,) = new_demo(session, steps=1)
    old_frame = store.get_step(session, demo_id, a)[0].frame_id
    store.rerecord_step(session, demo_id, a, snapshot(77, x=0.55, width=0.03))
    step, _ = store.get_step(session, demo_id, a)
    assert step.ee_position[0] == 0.55 and step.gripper_width == 0.03
    assert step.frame_id != old_frame and count(db, Frame) == 1


# -- examples and frames ----------------------------------------------------------------------


def test_examples_belong_to_pick_steps_and_delete_drops_their_frames(db, session):
    demo_id, (hover,) = new_demo(session, steps=1)
    with pytest.raises(InvalidRequest, match="pick steps only"):
        store.add_example(session, demo_id, hover, snapshot(40))
    pick = store.add_step(session, demo_id, "pick", snapshot(41))
    first = store.add_example(session, demo_id, pick.id, snapshot(42, x=0.45))
    second = store.add_example(session, demo_id, pick.id, snapshot(43, x=0.5))
    listed = store.list_examples(session, demo_id, pick.id)
    assert [(e.id, e.ee_position[0]) for e in listed] == [(first.id, 0.45), (second.id, 0.5)]
    assert count(db, Frame) == 4
    store.delete_example(session, demo_id, pick.id, first.id)
    assert [e.id for e in store.list_examples(session, demo_id, pick.id)] == [second.id]
    assert count(db, Frame) == 3


def test_the_same_image_is_stored_once(db, session):
    demo_id, _ = new_demo(session, steps=3)
    store.add_step(session, demo_id, "move", snapshot(1))
    store.add_step(session, demo_id, "move", snapshot(1))
    steps = store.get_demonstration(session, demo_id).steps
    assert steps[1].frame_id == steps[3].frame_id == steps[4].frame_id
    assert count(db, Frame) == 3


def test_a_failure_inside_the_transaction_leaves_no_step_and_no_frame(db, session, monkeypatch):
    demo_id, _ = new_demo(session, steps=1)
    stored = []

    def insert_then_fail(s, step):
        stored.append(s.scalar(select(func.count()).select_from(Frame)))  # the frame is in
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(store, "_insert_step", insert_then_fail)
    with pytest.raises(RuntimeError, match="disk on fire"):
        store.add_step(session, demo_id, "move", snapshot(99), position=0)
    assert stored == [2]
    assert count(db, Frame) == 1 and count(db, Step) == 1
    assert len(order(session, demo_id)) == 1
