"""The controller contract: a controller declares what it needs (actions, camera, depth, a trained
model of a kind, a tool), and a replay whose steps' controllers lack something is refused when it
starts, with a 409 that names it, before the robot moves."""

from __future__ import annotations

from typing import ClassVar

import pytest

from server.controllers import (
    Controller,
    Needs,
    Outcome,
    StepContext,
    StepResult,
    StepTarget,
    default_registry,
    unmet_needs,
)
from server.services import training_runs as runs


class ModelSkill(Controller):
    """A learned skill of the shape the next ones take: it cannot run without its model (no
    fallback), and counts how often it ran."""

    name = "model_skill"
    needs: ClassVar[Needs] = Needs(actions=("pick",), wrist_camera=True, model="graspnet")

    def __init__(self) -> None:
        self.executed = 0

    def execute(self, context: StepContext) -> StepResult:
        self.executed += 1
        return StepResult(Outcome.SUCCEEDED, self.name, 0.0)


class SuctionSkill(ModelSkill):
    name = "suction_skill"
    needs: ClassVar[Needs] = Needs(actions=("pick",), tool="suction")


def _step(action: str = "pick", step_id: int | None = 7) -> StepTarget:
    return StepTarget(index=1, action=action, ee_position=(0.4, 0.0, 0.1),
                      ee_orientation=(1.0, 0.0, 0.0, 0.0),
                      joint_positions=(0.0,) * 7, step_id=step_id)


def test_the_simulated_panda_meets_the_smart_grasp_controllers_needs(robot):
    smart = default_registry().get("smart_grasp")
    assert {"wrist_camera", "wrist_depth"} <= robot.capabilities and robot.tool == "parallel_gripper"
    # its model is optional: without one it falls back to Cartesian, and says so
    assert unmet_needs(smart.needs, _step(), robot, lambda kind, step_id: False) == []


def test_each_unmet_need_is_named(robot):
    needs = Needs(actions=("pick",), depth=True, model="graspnet", tool="suction")
    missing = unmet_needs(needs, _step("place"), robot, lambda kind, step_id: False)
    assert len(missing) == 3
    text = " | ".join(missing)
    assert "a pick step (this one is a place step)" in text
    assert "suction on the flange" in text and "parallel gripper" in text
    assert "a trained graspnet model" in text
    assert unmet_needs(needs, _step("pick"), robot, lambda kind, step_id: kind == "graspnet")[0].startswith(
        "the suction")


def _pick_demo(client, app, pick_demonstration):
    demo, _, pick = pick_demonstration(app.state.database)
    return demo, pick


def test_a_step_without_the_model_its_controller_needs_is_refused_at_run_start(
        app, client, pick_demonstration, tiny_training):
    skill = app.state.controllers.register(ModelSkill())
    demo, pick = _pick_demo(client, app, pick_demonstration)
    before = client.get("/api/robot/state").json()["joint_positions"]
    refused = client.post(f"/api/demonstrations/{demo}/replay",
                          json={"controllers": {str(pick): "model_skill"}})
    assert refused.status_code == 409, refused.text
    detail = refused.json()["detail"]
    assert "step 2 (pick)" in detail and "model_skill" in detail and "a trained graspnet model" in detail
    assert skill.executed == 0  # nothing ran, the first step included
    assert client.get("/api/robot/state").json()["joint_positions"] == pytest.approx(before, abs=1e-4)
    [stored] = client.get("/api/replays").json()["items"]  # the refusal is on record, with why
    assert stored["status"] == "refused" and "a trained graspnet model" in stored["error"]

    with app.state.database.session() as session:  # once the step has a model, the same run starts
        run = runs.create_run(session, pick, tiny_training)
    assert runs.execute_run(app.state.database.url, run.id, "test-worker") == "succeeded"
    started = client.post(f"/api/demonstrations/{demo}/replay",
                          json={"controllers": {str(pick): "model_skill"}, "first": 1})
    assert started.status_code == 202, started.text
    app.state.replay_service.engine.wait(30)
    assert skill.executed == 1


def test_a_controller_needing_another_tool_or_action_is_refused_naming_it(app, client, pick_demonstration):
    app.state.controllers.register(SuctionSkill())
    demo, pick = _pick_demo(client, app, pick_demonstration)
    tool = client.post(f"/api/demonstrations/{demo}/replay",
                       json={"controllers": {str(pick): "suction_skill"}})
    assert tool.status_code == 409 and "the suction on the flange" in tool.json()["detail"]
    move = client.get(f"/api/demonstrations/{demo}").json()["steps"][0]["id"]
    wrong = client.post(f"/api/demonstrations/{demo}/replay",
                        json={"controllers": {str(move): "smart_grasp"}})
    assert wrong.status_code == 409, wrong.text
    assert "step 1 (move) with the smart_grasp controller needs a pick step" in wrong.json()["detail"]
