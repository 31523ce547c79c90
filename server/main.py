"""The FastAPI application.

Usage::

    app = create_app()                      # settings from the environment, a new SimPanda
    app = create_app(settings, robot=sim)   # e.g. tests: a robot that is already connected

The database is migrated to the latest schema and the robot connected in the lifespan, not at
import or in ``create_app`` (which raises ``ValueError`` for settings that cannot make a robot,
such as an unknown scene preset). A robot passed in stays connected at shutdown (its owner
disconnects it); one the app created is disconnected.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import threading
from collections.abc import AsyncIterator

import anyio
from fastapi import FastAPI

from server.api.errors import install_exception_handlers
from server.api.routes import api_router
from server.api.routes.ui import mount_frontend
from server.api.schemas.robot import RobotStateOut
from server.api.security import install_security, websocket_admission
from server.controllers import GraspModel, default_registry
from server.core.config import Settings
from server.db.database import Database
from server.services import training_runs
from server.services.events import EventBus, publish_robot_state
from server.services.frames import ThumbnailCache
from server.services.learning import GraspModels
from server.services.replay import ReplayEngine
from server.services.replays import HEARTBEAT_S, ReplayService
from server.services.robot import RobotService, build_sim_robot
from server.services.scene import SceneService
from server.services.training import TrainingService
from server.services.training_events import publish_training_progress
from server.services.training_process import RunReaper, training_queue
from server.services.viewer import Viewer
from sim_backend.robot import Robot
from workers.consumer import TrainingConsumer

log = logging.getLogger(__name__)


def _warm_up_renderer(robot: Robot) -> threading.Thread:
    """Start the camera's render process in the background, so that the first frame a user asks
    for does not wait seconds for it (nothing is rendered until someone asks)."""
    def run() -> None:
        try:
            robot.start_renderer()
        except Exception as exc:  # noqa: BLE001 - frame requests will report it again
            log.warning("the camera renderer did not start: %s", exc)

    thread = threading.Thread(target=run, name="cobot-renderer-start", daemon=True)
    thread.start()
    return thread


async def _watch_replays(replays: ReplayService, stale_after_s: float) -> None:
    """The heartbeat of this server's active replay, and closing the replays of servers that died
    (every half stale time)."""
    every = min(HEARTBEAT_S, stale_after_s / 2)
    rounds = max(1, round(stale_after_s / 2 / every))
    for round_ in itertools.count(1):
        await asyncio.sleep(every)
        try:
            await anyio.to_thread.run_sync(replays.heartbeat)
            if round_ % rounds == 0:
                await anyio.to_thread.run_sync(replays.close_interrupted)
        except Exception:  # noqa: BLE001 - the database may be away; try again next round
            log.warning("could not write the replay heartbeat or close interrupted replays", exc_info=True)


def create_app(settings: Settings | None = None, robot: Robot | None = None) -> FastAPI:
    settings = settings or Settings()
    owned = robot is None
    active = build_sim_robot(settings) if robot is None else robot  # not connected yet

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        log.info("opening the database (migrating to the latest schema)")
        database = await anyio.to_thread.run_sync(Database.open, settings.database_url)
        app.state.database = database
        queue = training_queue(settings)
        app.state.training_queue = queue
        app.state.training = TrainingService(database, queue, app.state.events, settings.auto_train)
        log.info("connecting the robot")
        await anyio.to_thread.run_sync(active.connect)
        service = RobotService(active, camera_fps=settings.camera_fps, limits=settings.safety_limits())
        app.state.robot_service = service
        app.state.scene_service = SceneService(active)
        engine = ReplayEngine(service, app.state.controllers, events=app.state.events,
                              defaults=settings.default_controllers, has_model=has_model)
        replays = ReplayService(database, engine, stale_after_s=settings.replay_stale_after_s)
        app.state.replay_service = replays
        await anyio.to_thread.run_sync(replays.close_interrupted)  # runs of a server that died
        warm_up = _warm_up_renderer(active) if owned else None
        viewer = None
        if settings.viser_enabled:  # the 3D view; a taken port leaves it off, not the server
            viewer = Viewer(service, database, host=settings.host, port=settings.viser_port,
                            events=app.state.events,
                            hand_guiding=settings.api_token is None,  # viser checks no token
                            admit=websocket_admission(settings.host_names, settings.cors_origins))
            await anyio.to_thread.run_sync(viewer.start)
        app.state.viewer = viewer
        state_task = asyncio.create_task(publish_robot_state(
            app.state.events,
            lambda: RobotStateOut.of(service).model_dump(mode="json"),
            settings.events_state_hz))
        training_task = asyncio.create_task(publish_training_progress(app.state.events, database))
        replay_watch = asyncio.create_task(_watch_replays(replays, settings.replay_stale_after_s))
        log.info("robot ready")
        consumer = None
        try:
            if settings.embedded_worker:
                reaper = RunReaper(settings.database_url, settings.training_stale_after_s)
                consumer = TrainingConsumer(queue, reaper, workers=settings.training_workers, embedded=True,
                                            reap_every_s=reaper.every_s)
                await anyio.to_thread.run_sync(consumer.start)
            yield
        finally:
            if viewer is not None:
                await anyio.to_thread.run_sync(viewer.stop)
            state_task.cancel()
            training_task.cancel()
            replay_watch.cancel()
            if consumer is not None:
                await anyio.to_thread.run_sync(consumer.stop)
            queue.close()
            await anyio.to_thread.run_sync(service.close)
            if warm_up is not None:  # a renderer started after disconnect would be orphaned
                await anyio.to_thread.run_sync(warm_up.join, 30.0)
            if owned:
                await anyio.to_thread.run_sync(active.disconnect)
            database.dispose()
            log.info("robot service shut down")

    app = FastAPI(
        title="Cobot Demonstrator",
        summary="Program a Franka Panda by demonstration and replay it with learned grasps.",
        version="0.1.0",
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.events = EventBus()
    app.state.grasp_models = GraspModels()

    def latest_model(step_id: int) -> GraspModel | None:
        """The step's latest checkpoint (a run still training will do), for the Smart grasp
        controller."""
        database = getattr(app.state, "database", None)
        if database is None:
            return None
        with database.read_session() as session:
            loaded = app.state.grasp_models.latest(session, step_id)
        return None if loaded is None else loaded.for_controller()

    def has_model(kind: str, step_id: int) -> bool:
        """Whether the step has a checkpoint of ``kind``, for the controllers' declared needs."""
        with app.state.database.read_session() as session:
            return training_runs.latest_checkpoint(session, step_id, kind) is not None

    app.state.controllers = default_registry(latest_model)
    unknown = set(settings.default_controllers.values()) - set(app.state.controllers.names())
    if unknown:
        raise ValueError(f"COBOT_DEFAULT_CONTROLLERS names unknown controllers {sorted(unknown)}: "
                         f"use {', '.join(app.state.controllers.names())}")
    app.state.thumbnails = ThumbnailCache()
    install_exception_handlers(app)
    install_security(app, settings)  # API token, CORS, body limits
    app.include_router(api_router)
    mount_frontend(app)  # after the API: /api/... always wins
    return app
