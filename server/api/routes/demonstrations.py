"""Demonstrations: create, list, edit; record steps from the live robot; extra examples of pick
steps. Frames of steps and examples are served by :mod:`server.api.routes.frames`.

With ``COBOT_AUTO_TRAIN`` on (the default), recording a pick step or adding an example to one
queues a training run for it (:meth:`server.services.learning.TrainingService.retrain`)."""

from __future__ import annotations

import logging

from fastapi import APIRouter, Query, Request, Response, status

from server.api.deps import ReadSessionDep, RobotServiceDep, SessionDep
from server.api.schemas.demonstrations import (
    AddedExampleOut,
    DemonstrationCreate,
    DemonstrationOut,
    DemonstrationPageOut,
    DemonstrationSummaryOut,
    DemonstrationUpdate,
    DuplicateRequest,
    ExampleOut,
    GripperAfterOut,
    MoveStepRequest,
    RecordedStepOut,
    RecordStepRequest,
    StepEditOut,
    StepOut,
    StepUpdate,
    UndoHistoryOut,
    UndoneOut,
)
from server.core.vocabulary import GRIPPER_ACTIONS
from server.errors import MAX_ID, Conflict, InvalidRequest
from server.services import demonstrations as store
from server.services import undo
from server.services.robot import RobotService
from sim_backend.robot import RobotError

log = logging.getLogger(__name__)

router = APIRouter(prefix="/demonstrations", tags=["demonstrations"])

NOT_FOUND = {404: {"description": "no demonstration (or step, or example) with this id"}}
RECORDING = {**NOT_FOUND,
             409: {"description": "the robot is moving: record when it stands still"},
             422: {"description": "invalid request, e.g. a pick with no hover step before it"}}


def _snapshot(robot: RobotService) -> store.Snapshot:
    state, rgb = robot.capture_still()
    return store.Snapshot.of(state, rgb)


# -- demonstrations ---------------------------------------------------------------------------


@router.post("", response_model=DemonstrationOut, status_code=status.HTTP_201_CREATED)
def create_demonstration(body: DemonstrationCreate, session: SessionDep,
                         response: Response) -> DemonstrationOut:
    demonstration = store.create_demonstration(session, body.name, body.description)
    response.headers["Location"] = f"/api/demonstrations/{demonstration.id}"
    return DemonstrationOut.from_detail(store.DemonstrationDetail(demonstration, [], {}))


@router.get("", response_model=DemonstrationPageOut)
def list_demonstrations(
    session: ReadSessionDep,
    offset: int = Query(0, ge=0, le=MAX_ID),
    limit: int = Query(50, ge=1, le=200),
) -> DemonstrationPageOut:
    """Newest first, with their step counts."""
    page = store.list_demonstrations(session, offset, limit)
    return DemonstrationPageOut(items=[DemonstrationSummaryOut.from_demonstration(s.demonstration,
                                                                                  s.step_count)
                                       for s in page.items],
                                total=page.total, offset=offset, limit=limit)


@router.get("/{demonstration_id}", response_model=DemonstrationOut, responses=NOT_FOUND)
def get_demonstration(demonstration_id: int, session: ReadSessionDep) -> DemonstrationOut:
    """The demonstration with its steps in order (poses, joints, gripper, frame URLs)."""
    return DemonstrationOut.from_detail(store.get_demonstration(session, demonstration_id))


@router.patch("/{demonstration_id}", response_model=DemonstrationSummaryOut, responses=NOT_FOUND)
def update_demonstration(demonstration_id: int, body: DemonstrationUpdate,
                         session: SessionDep) -> DemonstrationSummaryOut:
    """Rename or describe a demonstration."""
    demonstration = store.update_demonstration(session, demonstration_id, body.name, body.description)
    steps = store.count_steps(session, demonstration_id)
    return DemonstrationSummaryOut.from_demonstration(demonstration, steps)


@router.post("/{demonstration_id}/duplicate", response_model=DemonstrationOut,
             status_code=status.HTTP_201_CREATED, responses=NOT_FOUND)
def duplicate_demonstration(demonstration_id: int, session: SessionDep, response: Response,
                            body: DuplicateRequest | None = None) -> DemonstrationOut:
    """A copy with the same steps and examples (sharing their frames)."""
    detail = store.duplicate_demonstration(session, demonstration_id, body.name if body else None)
    response.headers["Location"] = f"/api/demonstrations/{detail.demonstration.id}"
    return DemonstrationOut.from_detail(detail)


@router.delete("/{demonstration_id}", status_code=status.HTTP_204_NO_CONTENT, responses=NOT_FOUND)
def delete_demonstration(demonstration_id: int, session: SessionDep) -> Response:
    """Delete it with its steps and examples (and the frames nothing else uses)."""
    store.delete_demonstration(session, demonstration_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


# -- steps ------------------------------------------------------------------------------------


@router.post("/{demonstration_id}/steps", response_model=RecordedStepOut,
             status_code=status.HTTP_201_CREATED, responses=RECORDING)
def record_step(demonstration_id: int, body: RecordStepRequest, session: SessionDep,
                robot: RobotServiceDep, request: Request, response: Response) -> RecordedStepOut:
    """Record the live robot as a step: end-effector pose, joints, gripper width and a fresh
    wrist-camera frame, written together. Then a pick closes the gripper and a place opens it;
    the step keeps the state from before, the answer says what the gripper holds after. A pick
    step is queued for training unless ``COBOT_AUTO_TRAIN`` is off (``training_run_id``)."""
    # Cheap checks first: no frame is rendered for a request that would be refused anyway (the
    # transaction that stores the step checks again).
    count = store.count_steps(session, demonstration_id)
    position = body.position if body.position is not None else count
    if body.action == "pick" and position == 0:
        raise InvalidRequest(store.PICK_NEEDS_HOVER)
    store.check_controller(body.controller, body.action)
    if body.action in GRIPPER_ACTIONS and robot.estop_engaged:
        raise Conflict(f"the emergency stop is engaged, so a {body.action} step could not "
                       "move the gripper: clear it (POST /api/robot/estop/clear) first")

    step = store.add_step(session, demonstration_id, body.action, _snapshot(robot),
                          body.position, body.controller)
    response.headers["Location"] = f"/api/demonstrations/{demonstration_id}/steps/{step.id}"
    gripper = _gripper_after(robot, body.action)
    run = request.app.state.training.retrain(step.id) if step.action == "pick" else None
    return RecordedStepOut(**StepOut.from_step(step).model_dump(), gripper=gripper,
                           training_run_id=run.id if run is not None else None)


def _gripper_after(robot: RobotService, action: str) -> GripperAfterOut:
    gripper_action = GRIPPER_ACTIONS.get(action)
    error = None
    if gripper_action is not None:
        try:
            robot.gripper(gripper_action)
        except (RobotError, Conflict) as exc:  # the step is stored: say what went wrong rather than fail
            log.warning("recorded a %s step but could not %s the gripper: %s", action, gripper_action, exc)
            error = str(exc)
    state = robot.state()
    return GripperAfterOut(action=gripper_action, width=state.gripper_width,
                           holding_object=state.holding_object, error=error)


@router.get("/{demonstration_id}/steps/{step_id}", response_model=StepOut, responses=NOT_FOUND)
def get_step(demonstration_id: int, step_id: int, session: ReadSessionDep) -> StepOut:
    step, examples = store.get_step(session, demonstration_id, step_id)
    return StepOut.from_step(step, examples)


@router.patch("/{demonstration_id}/steps/{step_id}", response_model=StepOut, responses=NOT_FOUND)
def update_step(demonstration_id: int, step_id: int, body: StepUpdate, session: SessionDep,
                robot: RobotServiceDep) -> StepOut:
    """Change a step's action, controller override, pose and/or joints. A pose alone gets its
    joints by inverse kinematics (422 if unreachable); joints alone get their pose."""
    store.update_step(session, demonstration_id, step_id, body.changes(), kinematics=robot,
                      workspace=robot.workspace)
    step, examples = store.get_step(session, demonstration_id, step_id)
    return StepOut.from_step(step, examples)


@router.post("/{demonstration_id}/steps/{step_id}/rerecord", response_model=StepOut, responses=RECORDING)
def rerecord_step(demonstration_id: int, step_id: int, session: SessionDep,
                  robot: RobotServiceDep, request: Request) -> StepOut:
    """Replace the step's pose, joints, gripper width and frame by the live robot's. The gripper
    is not touched. A pick step right after it learns from its frame (its hover): that pick is
    queued for training again unless ``COBOT_AUTO_TRAIN`` is off."""
    before = store.step_record(session, demonstration_id, step_id)  # 404 before rendering a frame
    store.rerecord_step(session, demonstration_id, step_id, _snapshot(robot))
    undo.rerecorded(session, demonstration_id, before)
    step, examples = store.get_step(session, demonstration_id, step_id)
    following = store.step_after(session, demonstration_id, step.position)
    if following is not None and following.action == "pick":
        request.app.state.training.retrain(following.id)
    return StepOut.from_step(step, examples)


@router.post("/{demonstration_id}/steps/{step_id}/move", response_model=DemonstrationOut,
             responses=NOT_FOUND)
def move_step(demonstration_id: int, step_id: int, body: MoveStepRequest,
              session: SessionDep) -> DemonstrationOut:
    """Move a step to another position; the answer is the demonstration in its new order."""
    step, _ = store.get_step(session, demonstration_id, step_id)
    detail = store.move_step(session, demonstration_id, step_id, body.position)
    undo.moved(session, demonstration_id, step_id, step.action, step.position, body.position)
    return DemonstrationOut.from_detail(detail)


@router.delete("/{demonstration_id}/steps/{step_id}", status_code=status.HTTP_204_NO_CONTENT,
               responses=NOT_FOUND)
def delete_step(demonstration_id: int, step_id: int, session: SessionDep) -> Response:
    """Delete a step and its examples; the steps after it move up (``POST .../undo`` puts it back)."""
    before = store.step_record(session, demonstration_id, step_id)
    store.delete_step(session, demonstration_id, step_id)
    undo.deleted(session, demonstration_id, before)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


# -- undo -------------------------------------------------------------------------------------


@router.get("/{demonstration_id}/undo", response_model=UndoHistoryOut, responses=NOT_FOUND)
def undo_history(demonstration_id: int, session: SessionDep) -> UndoHistoryOut:
    """The step edits that can be undone (the newest 20: steps deleted, re-recorded or moved,
    examples added), newest first."""
    return UndoHistoryOut(items=[StepEditOut.from_row(e) for e in undo.history(session, demonstration_id)])


@router.post("/{demonstration_id}/undo", response_model=UndoneOut,
             responses={**NOT_FOUND,
                        409: {"description": "nothing to undo, or it cannot be undone any more"}})
def undo_last_edit(demonstration_id: int, session: SessionDep, request: Request) -> UndoneOut:
    """Undo the newest step edit: a deleted step comes back (with its examples and frames), a
    re-recorded one gets its old pose and frame, a moved one its old place, an added example
    goes. A pick step whose data changed is queued for training again (``COBOT_AUTO_TRAIN``)."""
    edit, step_id = undo.undo_last(session, demonstration_id)
    detail = store.get_demonstration(session, demonstration_id)
    at = next((i for i, step in enumerate(detail.steps) if step.id == step_id), None)
    if at is not None and edit.kind != "move":
        # the pick whose data changed: the step itself (its examples), or the pick it is the hover of
        picks = [detail.steps[at]] if edit.kind != "rerecord" else []
        picks += detail.steps[at + 1:at + 2] if edit.kind != "example" else []
        for step in picks:
            if step.action == "pick":
                request.app.state.training.retrain(step.id)
    remaining = len(undo.history(session, demonstration_id))
    return UndoneOut(undone=StepEditOut.from_row(edit), remaining=remaining,
                     demonstration=DemonstrationOut.from_detail(detail))


# -- examples ---------------------------------------------------------------------------------


@router.post("/{demonstration_id}/steps/{step_id}/examples", response_model=AddedExampleOut,
             status_code=status.HTTP_201_CREATED, responses=RECORDING)
def add_example(demonstration_id: int, step_id: int, session: SessionDep, robot: RobotServiceDep,
                request: Request) -> AddedExampleOut:
    """One more hover example for a pick step: the live wrist-camera frame and the pose it was
    seen from (jog above the object first, as for the original hover step). The step is queued
    for training again unless ``COBOT_AUTO_TRAIN`` is off (a run still active for it is
    cancelled: it learns without this example)."""
    step, _ = store.get_step(session, demonstration_id, step_id)
    if step.action != "pick":  # refused before a frame is rendered; checked again when stored
        raise InvalidRequest(f"step {step_id} is a {step.action!r} step: extra examples "
                                   "belong to pick steps only")
    example = store.add_example(session, demonstration_id, step_id, _snapshot(robot))
    undo.example_added(session, demonstration_id, step_id, example.id, step.position)
    run = request.app.state.training.retrain(step_id)
    return AddedExampleOut(**ExampleOut.from_example(example).model_dump(),
                           training_run_id=run.id if run is not None else None)


@router.get("/{demonstration_id}/steps/{step_id}/examples", response_model=list[ExampleOut],
            responses=NOT_FOUND)
def list_examples(demonstration_id: int, step_id: int, session: ReadSessionDep) -> list[ExampleOut]:
    return [ExampleOut.from_example(e) for e in store.list_examples(session, demonstration_id, step_id)]


@router.delete("/{demonstration_id}/steps/{step_id}/examples/{example_id}",
               status_code=status.HTTP_204_NO_CONTENT, responses=NOT_FOUND)
def delete_example(demonstration_id: int, step_id: int, example_id: int, session: SessionDep) -> Response:
    store.delete_example(session, demonstration_id, step_id, example_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
