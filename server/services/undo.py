"""Undo of a demonstration's step edits: the newest :data:`UNDO_DEPTH` changes (a step deleted,
re-recorded or moved, an example added) are kept in the database, so an undo survives a reload
of the page and a restart of the server.

Each change is journaled after it is made, with what it takes to put things back (for a deleted
or re-recorded step, its old fields and the PNG bytes of its frames: the change may have left
them unused, and so deleted). Undo applies the newest entry and drops it.
"""

from __future__ import annotations

import base64
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from server.db.models import Demonstration, StepEdit
from server.errors import Conflict, NotFound, check_id
from server.services import demonstrations as store

UNDO_DEPTH = 20
"""Changes kept per demonstration."""


@contextmanager
def _transaction(session: Session) -> Iterator[Session]:
    session.expunge_all()  # as in the store: start from a clean identity map
    with session.begin():
        yield session


def _encode(record: dict[str, Any]) -> dict[str, Any]:
    frames = {str(frame_id): {"png": base64.b64encode(f.png).decode("ascii"), "width": f.width,
                              "height": f.height} for frame_id, f in record["frames"].items()}
    return {**record, "frames": frames}


def _decode(record: dict[str, Any]) -> dict[str, Any]:
    frames = {int(frame_id): store.StoredFrame(base64.b64decode(f["png"]), f["width"], f["height"])
              for frame_id, f in record.get("frames", {}).items()}
    return {**record, "frames": frames}


def _step_label(action: str, position: int) -> str:
    return f"step {position + 1} ({action})"


def record(session: Session, demonstration_id: int, kind: str, label: str, undo: dict[str, Any]) -> None:
    """Journal a change that was just made; the oldest beyond :data:`UNDO_DEPTH` are dropped."""
    with _transaction(session):
        session.add(StepEdit(demonstration_id=demonstration_id, kind=kind, label=label, undo=undo))
        session.flush()
        keep = select(StepEdit.id).where(StepEdit.demonstration_id == demonstration_id) \
            .order_by(StepEdit.id.desc()).limit(UNDO_DEPTH)
        session.execute(delete(StepEdit).where(StepEdit.demonstration_id == demonstration_id,
                                               StepEdit.id.not_in(keep)))


def deleted(session: Session, demonstration_id: int, before: dict[str, Any]) -> None:
    record(session, demonstration_id, "delete", f"delete {_step_label(before['action'], before['position'])}",
           _encode(before))


def rerecorded(session: Session, demonstration_id: int, before: dict[str, Any]) -> None:
    label = f"re-record {_step_label(before['action'], before['position'])}"
    record(session, demonstration_id, "rerecord", label, _encode({**before, "examples": []}))


def moved(session: Session, demonstration_id: int, step_id: int, action: str, old: int, new: int) -> None:
    if old != new:
        record(session, demonstration_id, "move", f"move step {old + 1} ({action}) to {new + 1}",
               {"step_id": step_id, "position": old})


def example_added(session: Session, demonstration_id: int, step_id: int, example_id: int,
                  position: int) -> None:
    record(session, demonstration_id, "example", f"add an example to step {position + 1} (pick)",
           {"step_id": step_id, "example_id": example_id})


def history(session: Session, demonstration_id: int) -> list[StepEdit]:
    """The changes that can be undone, newest first."""
    check_id(demonstration_id, "demonstration")
    with _transaction(session):
        if session.get(Demonstration, demonstration_id) is None:
            raise NotFound(f"demonstration {demonstration_id} does not exist")
        edits = list(session.scalars(select(StepEdit).where(StepEdit.demonstration_id == demonstration_id)
                                     .order_by(StepEdit.id.desc())))
    return edits


def undo_last(session: Session, demonstration_id: int) -> tuple[StepEdit, int]:
    """Undo the newest change of the demonstration; returns it and the id its step has now (a
    step put back gets a new one). :class:`Conflict` when there is nothing to undo, or the change
    cannot be undone any more (its step is gone)."""
    edits = history(session, demonstration_id)
    if not edits:
        raise Conflict("there is nothing to undo in this demonstration")
    edit = edits[0]
    undo = _decode(edit.undo)
    step_id = undo["step_id"]
    try:
        if edit.kind == "delete":
            step_id = store.restore_step(session, demonstration_id, undo).id
            _renumber(session, demonstration_id, undo["step_id"], step_id)
        elif edit.kind == "rerecord":
            store.restore_recording(session, demonstration_id, undo)
        elif edit.kind == "move":
            store.move_step(session, demonstration_id, undo["step_id"], undo["position"])
        elif edit.kind == "example":
            store.delete_example(session, demonstration_id, undo["step_id"], undo["example_id"])
    except NotFound as exc:
        _drop(session, edit.id)
        raise Conflict(f"cannot undo “{edit.label}” any more: {exc}") from None
    _drop(session, edit.id)
    return edit, step_id


def _drop(session: Session, edit_id: int) -> None:
    with _transaction(session):
        session.execute(delete(StepEdit).where(StepEdit.id == edit_id))


def _renumber(session: Session, demonstration_id: int, old_id: int, new_id: int) -> None:
    """A step put back has a new id: the older changes of it name that one now."""
    with _transaction(session):
        for edit in session.scalars(select(StepEdit).where(StepEdit.demonstration_id == demonstration_id)):
            if edit.undo.get("step_id") == old_id:
                edit.undo = {**edit.undo, "step_id": new_id}
