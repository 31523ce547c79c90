"""One router per resource, all mounted under ``/api``."""

from fastapi import APIRouter

from server.api.routes import camera, events, health, replays, robot, scene

api_router = APIRouter(prefix="/api")
api_router.include_router(health.router)
api_router.include_router(robot.router)
api_router.include_router(camera.router)
api_router.include_router(scene.router)
api_router.include_router(events.router)
api_router.include_router(replays.router)
