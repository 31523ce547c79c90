from fastapi import APIRouter

from server.api.deps import RobotServiceDep, SettingsDep
from server.api.schemas.health import HealthOut
from sim_backend.robot import RobotError

router = APIRouter(tags=["health"])


@router.get("/health", response_model=HealthOut)
def health(service: RobotServiceDep, settings: SettingsDep) -> HealthOut:
    """Whether the server and its robot are up; answers even when the robot is not."""
    sim_time = None
    if service.connected:
        try:
            sim_time = service.state().time
        except (RobotError, TimeoutError):
            pass
    realtime = service.robot.realtime
    if realtime is None:  # the backend does not say: as configured
        realtime = settings.realtime
    return HealthOut(status="ok" if sim_time is not None else "degraded",
                     robot_connected=service.connected, sim_time=sim_time,
                     renderer=service.renderer_name, realtime=realtime)
