"""Dependencies shared by the routers."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, Query, Request
from sqlalchemy.orm import Session

from server.core.config import Settings
from server.db.database import Database
from server.errors import MAX_ID
from server.services.replays import ReplayService
from server.services.robot import RobotService
from server.services.scene import SceneService
from server.services.training import TrainingService


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_database(request: Request) -> Database:
    return request.app.state.database


def get_session(request: Request) -> Iterator[Session]:
    """A session per request; services open their own transactions (``session.begin()``)."""
    with request.app.state.database.session() as session:
        yield session


def get_replay_service(request: Request) -> ReplayService:
    return request.app.state.replay_service


def get_training_service(request: Request) -> TrainingService:
    return request.app.state.training


def get_read_session(request: Request) -> Iterator[Session]:
    """A session per request that only reads (GET endpoints)."""
    with request.app.state.database.read_session() as session:
        yield session


def get_robot_service(request: Request) -> RobotService:
    return request.app.state.robot_service


def get_scene_service(request: Request) -> SceneService:
    return request.app.state.scene_service


def wait_query(
    wait: Annotated[bool | None, Query(description="false: answer 202 as soon as the motion runs")] = None,
) -> bool | None:
    return wait


SettingsDep = Annotated[Settings, Depends(get_settings)]
DatabaseDep = Annotated[Database, Depends(get_database)]
SessionDep = Annotated[Session, Depends(get_session)]
ReadSessionDep = Annotated[Session, Depends(get_read_session)]
RobotServiceDep = Annotated[RobotService, Depends(get_robot_service)]
SceneServiceDep = Annotated[SceneService, Depends(get_scene_service)]
TrainingDep = Annotated[TrainingService, Depends(get_training_service)]
ReplayServiceDep = Annotated[ReplayService, Depends(get_replay_service)]
WaitQuery = Annotated[bool | None, Depends(wait_query)]
# Paging and id filters of list endpoints, bounded like row ids (larger ones cannot bind).
OffsetQuery = Annotated[int, Query(ge=0, le=MAX_ID, description="items to skip")]
LimitQuery = Annotated[int, Query(ge=1, le=200, description="items at most")]
IdFilterQuery = Annotated[int | None, Query(ge=1, le=MAX_ID, description="only those of this id")]


def resolve_wait(body_wait: bool | None, query_wait: bool | None) -> bool:
    """The body's ``wait`` wins over the query's; both absent means wait."""
    if body_wait is not None:
        return body_wait
    return True if query_wait is None else query_wait
