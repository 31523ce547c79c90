"""Server settings: the one place that reads the environment.

Every field can be set through an environment variable named ``COBOT_`` + the field name in
upper case, e.g. ``COBOT_PORT=9000`` or ``COBOT_DATABASE_URL=postgresql+psycopg://...``.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from server.core.vocabulary import ACTIONS, DEFAULT_CONTROLLERS
from sim_backend.kinematics import Workspace
from sim_backend.robot import MIN_SPEED
from sim_backend.safety import SafetyLimits

DEFAULT_DATA_DIR = Path("~/.cobot")
ORIGIN = re.compile(r"^https?://[^/?#\s]+$")
"""A browser origin: scheme, host and port, nothing after."""


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="COBOT_", extra="ignore")

    host: str = "127.0.0.1"
    port: int = Field(8000, ge=1, le=65535)
    data_dir: Path = DEFAULT_DATA_DIR
    """Where the SQLite database, task queue and logs live (not created until needed)."""
    database_url: str | None = None
    """SQLAlchemy URL; defaults to a SQLite file in ``data_dir``."""
    redis_url: str | None = None
    """Redis for the task queue when scaling out; ``None`` uses the embedded SQLite queue."""
    queue_name: str = Field("cobot", min_length=1, max_length=100, pattern=r"^[A-Za-z0-9_.-]+$")
    """Name of the training task queue (workers and servers sharing a Redis use the same one)."""
    embedded_worker: bool = True
    """``cobot serve`` runs a training consumer itself; false: only ``cobot worker`` trains."""
    training_workers: int = Field(1, ge=1, le=64)
    """Training runs at once per consumer (each in a process of its own)."""
    training_stale_after_s: float = Field(30.0, ge=1.0, le=3600.0)
    """A running training run whose heartbeat is older than this is re-queued (its worker died)."""
    training_nice: int = Field(10, ge=0, le=19)
    """Niceness of training processes: they get the CPU only when the robot, the camera and the
    API leave it (0: same priority as the server)."""
    replay_stale_after_s: float = Field(10.0, ge=2.0, le=3600.0)
    """A replay still running or paused whose server has not written its heartbeat for this long
    is closed as ``interrupted`` (its server died; with several servers on one database). Runs of
    a dead server process on this host are closed at once, at start-up."""
    auto_train: bool = True
    """Recording a pick step, or adding an example to one, queues a training run for it (one
    still active for the step is cancelled: it trains on out-of-date data). False: train only
    on request (``POST .../steps/{id}/train``)."""
    viser_enabled: bool = True
    """``cobot serve`` starts the 3D view (viser) on ``viser_port``; false: no 3D view."""
    viser_port: int = Field(8080, ge=0, le=65535)
    """Port of the 3D view, on ``host`` (0: any free port). When it is taken the server starts
    without the 3D view and says why (``GET /api/viewer``, and a warning in its log)."""
    camera_width: int = Field(640, ge=64, le=1920)
    camera_height: int = Field(480, ge=48, le=1080)
    camera_fps: int = Field(15, ge=1, le=60)
    """Upper bound on how often the wrist camera is rendered for streams."""
    events_state_hz: float = Field(20.0, ge=1.0, le=100.0)
    """How often the events WebSocket sends the robot state."""
    default_controllers: dict[str, str] = Field(default_factory=lambda: dict(DEFAULT_CONTROLLERS))
    """Controller per action for steps that neither the run nor the step overrides, e.g.
    ``COBOT_DEFAULT_CONTROLLERS='{"move": "cartesian", "pick": "cartesian", "place": "cartesian"}'``."""
    workspace_lower: tuple[float, float, float] = Workspace().lower
    """Lower corner (x, y, z metres, robot base frame) of the box the end effector must stay in,
    for every motion (jog, replay, controllers, 3D view), e.g.
    ``COBOT_WORKSPACE_LOWER='[0.2, -0.5, 0.02]'``."""
    workspace_upper: tuple[float, float, float] = Workspace().upper
    """Upper corner of that box."""
    speed_limit: float = Field(1.0, ge=MIN_SPEED, le=1.0)
    """Cap on every motion's speed, as a fraction of the arm's (e.g. 0.25 for a cell where people
    work beside the arm): faster requests run at this speed."""
    realtime: bool = True
    """Run the simulation at wall-clock rate (false: as fast as the CPU allows)."""
    renderer: Literal["auto", "egl", "tiny"] = "auto"
    scene_preset: str = Field("default", min_length=1)
    api_token: str | None = Field(None, repr=False)
    """When set, every request under ``/api`` but ``/api/health`` must carry it, as
    ``Authorization: Bearer <token>`` or (WebSocket, images) ``?access_token=<token>``
    (:mod:`server.api.security`); binding a non-loopback host requires it."""
    cors_origins: Annotated[list[str], NoDecode] = Field(default_factory=list)
    """Browser origins of other sites allowed to call the API (CORS), e.g.
    ``COBOT_CORS_ORIGINS=http://hmi.local:3000,https://mes.example`` or a JSON list; empty (the
    default): only the server's own page."""
    allowed_hosts: Annotated[list[str], NoDecode] = Field(default_factory=list)
    """Names by which browsers may reach the server (the ``Host`` header; others are refused:
    DNS rebinding), e.g. ``COBOT_ALLOWED_HOSTS=cobot.lab,10.0.0.5``; ``*.lab`` for subdomains,
    ``*`` for any. Empty (the default): ``host``, ``localhost``, ``127.0.0.1`` and ``::1``; any
    name when ``host`` is every interface (``0.0.0.0``), where the API token is required."""
    max_body_bytes: int = Field(1024 * 1024, ge=1024, le=1024**3)
    """Largest request body accepted (413 beyond it); the archive import has its own, larger
    limit (``server.services.archive.MAX_ARCHIVE_BYTES``)."""

    @field_validator("default_controllers")
    @classmethod
    def _every_action_has_a_controller(cls, value: dict[str, str]) -> dict[str, str]:
        actions = set(ACTIONS)
        if set(value) != actions:
            raise ValueError(f"give a controller for exactly the actions {sorted(actions)}, got "
                             f"{sorted(value)}")
        return value

    @field_validator("cors_origins", "allowed_hosts", mode="before")
    @classmethod
    def _split_origins(cls, value: Any) -> Any:
        if isinstance(value, str):  # from the environment: a JSON list or comma-separated
            text = value.strip()
            value = json.loads(text) if text.startswith("[") else text.split(",")
        return value

    @field_validator("cors_origins")
    @classmethod
    def _check_origins(cls, value: list[str]) -> list[str]:
        origins = [origin.strip().rstrip("/") for origin in value if origin.strip()]
        for origin in origins:
            if origin != "*" and not ORIGIN.match(origin):
                raise ValueError(f"{origin!r} is not an origin: give scheme://host[:port] without "
                                 "a path, e.g. http://10.0.0.5:8000")
        return origins

    @field_validator("allowed_hosts")
    @classmethod
    def _check_hosts(cls, value: list[str]) -> list[str]:
        hosts = [host.strip().lower().strip("[]") for host in value if host.strip()]
        for host in hosts:
            if not re.fullmatch(r"\*|(\*\.)?[a-z0-9_.:-]+", host):
                raise ValueError(f"{host!r} is not a host name: give names or addresses without scheme "
                                 "or port, e.g. cobot.lab,10.0.0.5 (or *.lab, or *)")
        return hosts

    @property
    def host_names(self) -> list[str]:
        """The ``Host`` names the server answers (:attr:`allowed_hosts` or its default)."""
        if self.allowed_hosts:
            return list(self.allowed_hosts)
        if self.host in ("0.0.0.0", "::", ""):
            return ["*"]
        return list(dict.fromkeys([self.host.lower().strip("[]"), "localhost", "127.0.0.1", "::1"]))

    @field_validator("data_dir")
    @classmethod
    def _expand_data_dir(cls, value: Path) -> Path:
        return value.expanduser()

    @field_validator("database_url", "redis_url", "api_token")
    @classmethod
    def _empty_is_none(cls, value: str | None) -> str | None:
        return value or None

    @field_validator("workspace_lower", "workspace_upper")
    @classmethod
    def _finite_corner(cls, value: tuple[float, float, float]) -> tuple[float, float, float]:
        if not all(math.isfinite(v) and abs(v) <= 2.0 for v in value):
            raise ValueError(f"give finite coordinates within 2 m of the robot base, got {list(value)}")
        return value

    @model_validator(mode="after")
    def _workspace_is_a_box(self) -> Settings:
        if not all(lo < hi for lo, hi in zip(self.workspace_lower, self.workspace_upper, strict=True)):
            raise ValueError(f"COBOT_WORKSPACE_LOWER {list(self.workspace_lower)} must be below "
                             f"COBOT_WORKSPACE_UPPER {list(self.workspace_upper)} on every axis")
        return self

    @property
    def workspace(self) -> Workspace:
        return Workspace(lower=self.workspace_lower, upper=self.workspace_upper)

    def safety_limits(self) -> SafetyLimits:
        """The limits every motion is checked against (:mod:`sim_backend.safety`)."""
        return SafetyLimits(workspace=self.workspace, speed_limit=self.speed_limit)

    @model_validator(mode="after")
    def _default_database_url(self) -> Settings:
        if self.database_url is None:
            self.database_url = f"sqlite:///{self.data_dir / 'cobot.db'}"
        return self
