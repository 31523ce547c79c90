"""One router per resource, all mounted under ``/api``."""

from fastapi import APIRouter

from server.api.routes import (
    archive,
    camera,
    controllers,
    demonstrations,
    events,
    frames,
    health,
    learning,
    replays,
    robot,
    scene,
    training,
    viewer,
)

api_router = APIRouter(prefix="/api")
api_router.include_router(health.router)
api_router.include_router(robot.router)
api_router.include_router(camera.router)
api_router.include_router(scene.router)
api_router.include_router(events.router)
api_router.include_router(controllers.router)
api_router.include_router(replays.router)
api_router.include_router(demonstrations.router)
api_router.include_router(frames.router)
api_router.include_router(archive.router)
api_router.include_router(training.router)
api_router.include_router(learning.router)
api_router.include_router(learning.live_router)
api_router.include_router(viewer.router)
