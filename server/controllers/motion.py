"""The Joint and Cartesian controllers: replay a step's recorded pose as it was recorded, then
perform the step's gripper action."""

from __future__ import annotations

from server.controllers.base import Controller, Outcome, StepContext, StepResult
from sim_backend.robot import MotionRefused, MotionResult, MotionStatus, RobotError
from sim_backend.safety import EStopEngaged


def error_outcome(context: StepContext, error: RobotError) -> Outcome:
    """What a robot error ends a step as: cancelled when the run was being stopped or the
    e-stop refused the command (the error is the stop reaching a command on its way), else
    failed."""
    return Outcome.CANCELLED if context.cancel.is_set() or isinstance(error, EStopEngaged) else Outcome.FAILED


DROP_CHECKS = 5
"""Times the grip is looked at, ``DROP_CHECK_S`` apart, before an object is taken for dropped (a
finger's contact may flicker for a physics step while the held object settles)."""
DROP_CHECK_S = 0.02


def dropped(context: StepContext) -> str | None:
    """The object the run carried, if the gripper no longer holds it (checked when a move ends and
    before a place lets go)."""
    if context.holding is None or context.step.action == "pick":
        return None
    for _ in range(DROP_CHECKS):
        if context.robot.get_state().holding_object == context.holding:
            return None
        context.robot.wait(DROP_CHECK_S)
    return context.holding


def finish_step(context: StepContext, controller: str, motion: MotionResult) -> StepResult:
    """After the arm reached the step's pose: close the gripper for a pick (and say whether it
    holds something), open it for a place. A move or place step that no longer holds the object
    the run picked fails as :attr:`Outcome.DROPPED` (before a place opens the gripper)."""
    robot, step = context.robot, context.step
    duration = motion.duration
    details = {"motion": motion.details}
    if motion.status is MotionStatus.STOPPED or context.cancel.is_set():
        return StepResult(Outcome.CANCELLED, controller, duration, details=details)
    lost = dropped(context)
    if lost is not None:
        return StepResult(Outcome.DROPPED, controller, duration,
                          error=f"the {lost} was dropped: the gripper no longer holds it", details=details)
    if motion.status is not MotionStatus.COMPLETED:
        return StepResult(Outcome.FAILED, controller, duration, error=f"motion {motion.status.value}",
                          details=details)
    if step.action == "pick":
        grip = robot.close_gripper()
        duration += grip.duration
        details["gripper_width"] = grip.width
        if grip.status is MotionStatus.STOPPED or context.cancel.is_set():
            return StepResult(Outcome.CANCELLED, controller, duration, details=details)
        if grip.holding_object is None:
            return StepResult(Outcome.MISSED, controller, duration, error="object not held", details=details)
        return StepResult(Outcome.SUCCEEDED, controller, duration, holding_object=grip.holding_object,
                          details=details)
    if step.action == "place":
        grip = robot.open_gripper()
        duration += grip.duration
        if grip.status is MotionStatus.STOPPED or context.cancel.is_set():
            return StepResult(Outcome.CANCELLED, controller, duration, details=details)
    return StepResult(Outcome.SUCCEEDED, controller, duration,
                      holding_object=robot.get_state().holding_object, details=details)


class _RecordedPoseController(Controller):
    def move(self, context: StepContext) -> MotionResult:
        raise NotImplementedError

    def execute(self, context: StepContext) -> StepResult:
        try:
            motion = self.move(context)
        except MotionRefused as exc:
            return StepResult(Outcome.REFUSED, self.name, 0.0, error=str(exc))
        except RobotError as exc:
            return StepResult(error_outcome(context, exc), self.name, 0.0, error=str(exc))
        return finish_step(context, self.name, motion)


class JointController(_RecordedPoseController):
    name = "joint"
    description = ("interpolates in joint space from the current joints to the recorded ones "
                   "(velocity- and acceleration-limited, all joints start and stop together)")

    def move(self, context: StepContext) -> MotionResult:
        return context.robot.move_to_joints(context.step.joint_positions, context.speed)


class CartesianController(_RecordedPoseController):
    name = "cartesian"
    description = ("moves the end effector in a straight line to the recorded pose, slerping the "
                   "orientation; refuses before moving if any part of the line is unreachable")

    def move(self, context: StepContext) -> MotionResult:
        return context.robot.move_to_pose(context.step.pose, context.speed)
