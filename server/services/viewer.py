"""The 3D view: a viser server (its own port, ``COBOT_VISER_PORT``) started by the app's
lifespan, showing

* the robot, its links posed from the live joint angles, and the end-effector frame;
* each step of the demonstration the page has open (or, until a page says which, the one edited
  last) as a coordinate frame labelled with its number and action;
* the end-effector path of the last replay;
* a transform gizmo on the end effector: dragging it moves the robot there (hand-guiding),
  through :meth:`RobotService.move_pose` and so through every check any other motion passes
  (e-stop, busy, workspace box, reach, joint limits, speed).

Hand-guiding keeps one target at a time: while a gizmo motion runs, a newer drag position
replaces the waiting one, which is sent when the motion has finished. A refusal is shown in the
view's panel and the gizmo snaps back to the real end effector when the drag ends; while nobody
drags it the gizmo follows the end effector. Only a client's drag moves the robot: viser calls the
gizmo's ``on_update`` for client messages only, never for the poses this module sets.

Viser checks no API token, so with ``COBOT_API_TOKEN`` set the view is shown without the gizmo
(nobody can move the robot through an unauthenticated port).

A browser lets any web site's page open a WebSocket to the view's port; ``admit`` (from the
app's security settings) is asked about each connection's ``Origin`` and ``Host`` as it opens,
before any of its messages is handled: one it refuses is closed (4403), and only the gizmo drags
of admitted clients move the robot.

Everything runs in two threads of the viewer's own (scene updates at ``rate_hz``; hand-guiding
motions), reading the robot through :meth:`RobotService.state`, which never renders.
"""

from __future__ import annotations

import logging
import math
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from sqlalchemy import func, select

from server.db.database import Database
from server.db.models import Demonstration, Step
from server.services.events import EventBus
from server.services.panda_model import matrix_to_wxyz, mesh_glb, panda_model
from server.services.robot import EStopEngaged, RobotService
from sim_backend.robot import MotionRefused, RobotBusy, RobotError, RobotState
from sim_backend.scene import BIN_POSITION, TABLE_POSITION, TABLE_TOP

log = logging.getLogger(__name__)

GIZMO = "/gizmo"
"""Scene name of the hand-guiding gizmo."""
DEFAULT_GUIDE_SPEED = 0.25
DEMONSTRATION_POLL_S = 0.5
"""How often the shown demonstration is checked for edits (one small query)."""
IDLE_PERIOD_S = 0.5
TABLE_SIZE = (1.0, 1.4)  # metres, x and y, around TABLE_POSITION (pybullet_data's table/table.urdf)
BIN_SIZE = (0.31, 0.31, 0.05)  # tray/traybox.urdf at the scene's scale of 0.5
"""How often the scene is updated while no client is connected."""
PATH_SPACING = 0.002
"""Replay path samples closer than this to the previous one are left out (metres)."""
MAX_PATH_POINTS = 20_000
PATH_REDRAW_S = 0.5
"""How often the path of a replay that runs is redrawn."""
FINISHED = ("succeeded", "failed", "stopped")
"""Replay statuses that end a run (:class:`server.services.replay.ReplayStatus`)."""
_STILL = 1e-5  # joint / gripper change (rad, m) below which the robot is not redrawn
_GIZMO_TOLERANCE = 1e-4  # metres / quaternion components


def xyzw_to_wxyz(q) -> tuple[float, float, float, float]:
    x, y, z, w = (float(v) for v in q)
    return (w, x, y, z)


def wxyz_to_xyzw(q) -> tuple[float, float, float, float]:
    w, x, y, z = (float(v) for v in q)
    norm = math.sqrt(w * w + x * x + y * y + z * z) or 1.0
    return (x / norm, y / norm, z / norm, w / norm)


Admit = Callable[[str | None, str | None], str | None]
"""``admit(origin, host) -> why refused, or None``: who may connect to the view."""


@dataclass(frozen=True)
class ViewerStatus:
    enabled: bool
    port: int | None = None
    """The port the viewer listens on (``None`` while off)."""
    reason: str | None = None
    """Why the viewer is off."""
    hand_guiding: bool = False


def check_port_free(host: str, port: int) -> None:
    """``OSError`` if ``host:port`` cannot be bound (viser would quietly take the next port)."""
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as asyncio's server does
        probe.bind((host, port))


class Viewer:
    def __init__(self, robot_service: RobotService, database: Database, *, host: str, port: int,
                 events: EventBus | None = None, hand_guiding: bool = True,
                 rate_hz: float = 15.0, admit: Admit | None = None) -> None:
        """``events``: the bus the replay engine publishes on (the replay path follows its
        ``replay_progress``, ``step_result`` and ``controller`` events). ``admit(origin, host)``:
        why a connection with these headers (``None`` where absent) is refused, ``None`` if it may
        connect (default: every one)."""
        self.robot_service = robot_service
        self.database = database
        self.host = host
        self.requested_port = port
        self.events = events
        self._stop_listening: Callable[[], None] | None = None
        self.rate_hz = rate_hz
        self._hand_guiding = hand_guiding
        self._admit: Admit = admit or (lambda origin, host: None)
        self._admitted: set[int] = set()
        """viser client ids whose connection ``admit`` let in: only their drags move the robot."""
        self.status = ViewerStatus(False, reason="not started")
        self._server = None
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._lock = threading.Lock()
        # the demonstration shown
        self._chosen_demonstration: int | None = None
        self._shown_revision: tuple | None = None
        self.shown_demonstration: int | None = None
        self._steps: list[dict] = []
        self._step_handles: list[tuple[Any, Any]] = []
        self._next_demo_poll = 0.0
        # the robot
        self._model = panda_model()
        self._links: dict[str, Any] = {}
        self._meshes_loaded = False
        self._meshes: list[str] = []
        self._last_drawn: np.ndarray | None = None
        self.ee_frame = None
        # the last replay's path
        self._path_lock = threading.Lock()
        self._path_run: int | None = None
        self._path_done = True
        self._path_dirty = False
        self._path_last_time = -math.inf
        self._path_points: list[tuple[float, float, float]] = []
        self._path_drawn = 0
        self._drawn_path = np.zeros((0, 3), np.float32)
        self._next_path_draw = 0.0
        self._path_handle = None
        # hand-guiding
        self.gizmo = None
        self._guide = threading.Condition()
        self._target: tuple[tuple[float, ...], tuple[float, ...]] | None = None
        self._dragging = False
        self._guiding = False  # a gizmo motion is being sent or runs
        self._message_handle = None
        self._demo_handle = None
        self._speed_handle = None
        self.message = ""

    # -- lifecycle -------------------------------------------------------------------------
    def start(self) -> ViewerStatus:
        """Listen on the configured port and start drawing; on failure (the port is taken, say)
        log a warning and return a disabled status: the app carries on without the view."""
        port = self.requested_port
        try:
            if port:
                check_port_free(self.host, port)
        except OSError as exc:
            return self._off(f"port {port} on {self.host} is not free ({exc.strerror or exc}); set "
                             "COBOT_VISER_PORT to a free port (or COBOT_VISER_ENABLED=false)")
        try:
            import viser

            server = viser.ViserServer(host=self.host, port=port, label="Cobot Demonstrator", verbose=False)
        except Exception as exc:  # noqa: BLE001 - the API must come up without its 3D view
            return self._off(f"the viser server did not start: {exc}")
        if port and server.get_port() != port:  # taken between the check and viser's bind
            server.stop()
            return self._off(f"port {port} on {self.host} is not free; set COBOT_VISER_PORT to a free port")
        self._server = server
        server._websock_server.on_client_connect(self._check_connection)  # awaited before its messages
        try:
            self._build_scene()
        except Exception as exc:  # noqa: BLE001
            server.stop()
            self._server = None
            return self._off(f"the 3D scene could not be built: {exc!r}")
        self.status = ViewerStatus(True, port=server.get_port(), hand_guiding=self._hand_guiding)
        if self.events is not None:
            self._stop_listening = self.events.listen(self._on_event)
        for target, name in ((self._draw_loop, "cobot-viewer"), (self._guide_loop, "cobot-viewer-guide")):
            thread = threading.Thread(target=target, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)
        log.info("3D view (viser) on http://%s:%d/", self.host, self.status.port)
        return self.status

    def _off(self, reason: str) -> ViewerStatus:
        log.warning("the 3D view is off: %s", reason)
        self.status = ViewerStatus(False, reason=reason)
        return self.status

    def stop(self) -> None:
        if self._stop_listening is not None:
            self._stop_listening()
            self._stop_listening = None
        self._stop.set()
        with self._guide:
            self._guide.notify_all()
        for thread in self._threads:
            thread.join(timeout=5.0)
        self._threads = []
        if self._server is not None:
            self._server.stop()
            self._server = None
        if self.status.enabled:
            self.status = ViewerStatus(False, reason="stopped")

    # -- what the page asks for --------------------------------------------------------------
    def show_demonstration(self, demonstration_id: int | None) -> None:
        """Show this demonstration's steps (``None``: the one edited last)."""
        with self._lock:
            self._chosen_demonstration = demonstration_id
            self._next_demo_poll = 0.0

    @property
    def chosen_demonstration(self) -> int | None:
        return self._chosen_demonstration

    # -- the scene ---------------------------------------------------------------------------
    def _build_scene(self) -> None:
        scene, gui = self._server.scene, self._server.gui
        scene.set_up_direction("+z")
        self._server.initial_camera.position = (1.6, -1.2, 1.0)
        self._server.initial_camera.look_at = (0.4, 0.0, 0.25)
        scene.add_grid("/floor", width=2.0, height=2.0, cell_size=0.1, section_size=0.5)
        workspace = self.robot_service.workspace
        scene.add_line_segments("/workspace", _box_edges(workspace.lower, workspace.upper),
                                colors=(120, 160, 230), thickness=1.5, thickness_units="screen")
        if callable(getattr(self.robot_service.robot, "list_objects", None)):
            # outlines, not surfaces: a PC without a GPU draws the view in software, and a table
            # filling the view slows every frame
            (tx, ty, _), (sx, sy) = TABLE_POSITION, TABLE_SIZE
            table = _box_edges((tx - sx / 2, ty - sy / 2, TABLE_TOP - 0.02),
                               (tx + sx / 2, ty + sy / 2, TABLE_TOP))
            scene.add_line_segments("/table", table, colors=(150, 120, 80), thickness=2.0,
                                    thickness_units="screen")
            (bx, by, bz), (wx, wy, wz) = BIN_POSITION, BIN_SIZE
            tray = _box_edges((bx - wx / 2, by - wy / 2, bz), (bx + wx / 2, by + wy / 2, bz + wz))
            scene.add_line_segments("/bin", tray, colors=(60, 90, 160), thickness=2.0,
                                    thickness_units="screen")
        scene.add_frame("/robot", show_axes=False)
        for link, visuals in self._model.visuals.items():
            if visuals:
                self._links[link] = scene.add_frame(f"/robot/{link}", show_axes=False)
        self.ee_frame = scene.add_frame("/ee", axes_length=0.08, axes_radius=0.004)
        scene.add_frame("/steps", show_axes=False)
        gui.add_markdown("**Cobot Demonstrator**: the live robot, the open demonstration's steps "
                         "and the last replay's path.")
        self._demo_handle = gui.add_markdown("No demonstration yet.")
        if self._hand_guiding:
            self._speed_handle = gui.add_slider("Guide speed", min=0.05, max=1.0, step=0.05,
                                                initial_value=DEFAULT_GUIDE_SPEED,
                                                hint="speed of hand-guiding motions (fraction of the limits)")
            self.gizmo = scene.add_transform_controls(GIZMO, scale=0.18, depth_test=False)
            self.gizmo.on_update(self._on_gizmo)
            self._message_handle = gui.add_markdown("")
            self._say("Drag the gizmo at the gripper to move the robot there.")
        else:
            gui.add_markdown("Hand-guiding is off: the API has a token (`COBOT_API_TOKEN`) and the 3D "
                             "view cannot check it.")
        try:
            state = self.robot_service.state()
        except (RobotError, TimeoutError) as exc:
            log.warning("3D view: no robot state yet (%s)", exc)
        else:
            self._draw_robot(state)
            if self.gizmo is not None:
                self._place_gizmo(state)

    def _load_meshes(self) -> None:
        scene = self._server.scene
        for link, visuals in self._model.visuals.items():
            for index, visual in enumerate(visuals):
                if self._stop.is_set():
                    return
                try:
                    glb = mesh_glb(visual.mesh)
                except Exception as exc:  # noqa: BLE001 - the frames still show the robot's pose
                    log.warning("3D view: could not load %s: %s", visual.mesh, exc)
                    continue
                # no shadows: a PC without a GPU renders the view in software
                scene.add_glb(f"/robot/{link}/visual{index}", glb, position=visual.origin[:3, 3],
                              wxyz=matrix_to_wxyz(visual.origin[:3, :3]), cast_shadow=False,
                              receive_shadow=False)
                self._meshes.append(f"{link}/{visual.mesh.parent.name}/{visual.mesh.name}")
        self._meshes_loaded = True

    def _draw_loop(self) -> None:
        period = 1.0 / self.rate_hz
        failures = 0
        while not self._stop.is_set():
            started = time.monotonic()
            if not self._meshes_loaded and self._server.get_clients():
                self._load_meshes()  # a second or two of work: only once someone looks
            try:
                self._tick()
                failures = 0
            except Exception as exc:  # noqa: BLE001 - keep drawing; the robot or database may come back
                failures += 1
                if failures in (1, 100) or failures % 1000 == 0:
                    log.warning("3D view: could not update the scene (%d times): %r", failures, exc)
            wait = period if self._server.get_clients() else IDLE_PERIOD_S
            self._stop.wait(max(0.0, wait - (time.monotonic() - started)))

    def _tick(self) -> None:
        state = self.robot_service.state()
        self._draw_robot(state)
        if self.gizmo is not None and not self._dragging and not self._guiding:
            self._place_gizmo(state)
        self._trace_replay()
        if time.monotonic() >= self._next_demo_poll:
            self._next_demo_poll = time.monotonic() + DEMONSTRATION_POLL_S
            self._refresh_demonstration()

    def _draw_robot(self, state: RobotState) -> None:
        values = np.array([*state.joint_positions, state.gripper_width], float)
        if self._last_drawn is not None and np.max(np.abs(values - self._last_drawn)) < _STILL:
            return
        poses = self._model.link_poses(state.joint_positions, state.gripper_width)
        with self._server.atomic():
            for link, handle in self._links.items():
                pose = poses[link]
                handle.position = pose[:3, 3]
                handle.wxyz = matrix_to_wxyz(pose[:3, :3])
            self.ee_frame.position = state.ee_pose.position
            self.ee_frame.wxyz = xyzw_to_wxyz(state.ee_pose.orientation)
        self._last_drawn = values

    def _place_gizmo(self, state: RobotState) -> None:
        position = np.asarray(state.ee_pose.position, float)
        wxyz = np.asarray(xyzw_to_wxyz(state.ee_pose.orientation))
        gizmo = self.gizmo
        if (np.max(np.abs(gizmo.position - position)) > _GIZMO_TOLERANCE
                or np.max(np.abs(gizmo.wxyz - wxyz)) > _GIZMO_TOLERANCE):
            gizmo.position = position
            gizmo.wxyz = wxyz

    # -- the demonstration's steps -----------------------------------------------------------
    def _refresh_demonstration(self) -> None:
        with self._lock:
            chosen = self._chosen_demonstration
        with self.database.read_session() as session:
            row = None
            if chosen is not None:
                row = session.execute(select(Demonstration.id, Demonstration.name, Demonstration.updated_at)
                                      .where(Demonstration.id == chosen)).first()
            if row is None:  # none chosen, or it was deleted: the one edited last
                row = session.execute(select(Demonstration.id, Demonstration.name, Demonstration.updated_at)
                                      .order_by(Demonstration.updated_at.desc(), Demonstration.id.desc())
                                      .limit(1)).first()
            if row is None:
                revision = None
            else:
                count, changed = session.execute(
                    select(func.count(Step.id), func.max(Step.updated_at))
                    .where(Step.demonstration_id == row.id)).one()
                revision = (row.id, row.name, row.updated_at, count, changed)
            if revision == self._shown_revision:
                return
            steps = [] if row is None else [
                {"position": s.position, "action": s.action, "ee_position": tuple(s.ee_position),
                 "ee_orientation": tuple(s.ee_orientation)}
                for s in session.execute(select(Step.position, Step.action, Step.ee_position,
                                                Step.ee_orientation)
                                         .where(Step.demonstration_id == row.id)
                                         .order_by(Step.position))]
        self._draw_steps(row, steps)
        self._shown_revision = revision

    def _draw_steps(self, row, steps: list[dict]) -> None:
        scene = self._server.scene
        with self._server.atomic():
            for frame, _ in self._step_handles:
                frame.remove()  # its label goes with it
            self._step_handles = []
            for step in steps:
                name = f"/steps/{step['position'] + 1}"
                frame = scene.add_frame(name, axes_length=0.05, axes_radius=0.003,
                                        position=step["ee_position"],
                                        wxyz=xyzw_to_wxyz(step["ee_orientation"]))
                label = scene.add_label(f"{name}/label", step_label(step), font_screen_scale=0.8)
                self._step_handles.append((frame, label))
        self._steps = steps
        self.shown_demonstration = None if row is None else row.id
        if self._demo_handle is not None:
            self._demo_handle.content = ("No demonstration yet." if row is None else
                                         f"Steps of **{_markdown_text(row.name)}** ({len(steps)}).")

    # -- the last replay's path --------------------------------------------------------------
    def _on_event(self, event_type: str, data: Any) -> None:
        """A replay event, in the replay's own thread: it starts before the run's first motion
        and each one comes right after a motion, so no motion of the run is missed or taken
        from before it."""
        if event_type not in ("replay_progress", "step_result", "controller") or not isinstance(data, dict):
            return
        run_id = data.get("run_id")
        with self._path_lock:
            if event_type == "replay_progress" and run_id != self._path_run:
                self._path_run, self._path_done = run_id, False
                self._path_points = []
                self._path_last_time = self.robot_service.state().time
            if run_id != self._path_run or self._path_done:
                return
            self._collect_path()
            if event_type == "replay_progress" and data.get("status") in FINISHED:
                self._path_done = True
            self._path_dirty = True

    def _trace_replay(self) -> None:
        with self._path_lock:
            if self._path_run is not None and not self._path_done:
                self._collect_path()  # a long motion shows while it runs
            changed = self._path_dirty or len(self._path_points) != self._path_drawn
            # the whole line goes to every client each time: while the run goes on, twice a second
            if not changed or (not self._path_done and time.monotonic() < self._next_path_draw):
                return
            self._path_dirty = False
            self._path_drawn = len(self._path_points)
            self._next_path_draw = time.monotonic() + PATH_REDRAW_S
            points = np.asarray(self._path_points, np.float32).reshape(-1, 3)
        self._draw_path(points)

    def _collect_path(self) -> None:
        samples = self.robot_service.robot.last_motion_path()
        points = self._path_points
        for t, position in samples:
            if t <= self._path_last_time:
                continue
            self._path_last_time = t
            if points and math.dist(points[-1], position) < PATH_SPACING:
                continue
            points.append(tuple(map(float, position)))
        if len(points) > MAX_PATH_POINTS:
            self._path_points = points[::2]

    def _draw_path(self, points: np.ndarray) -> None:
        self._drawn_path = points
        if self._path_handle is not None:
            self._path_handle.remove()
            self._path_handle = None
        if len(points) >= 2:
            self._path_handle = self._server.scene.add_line_segments(
                "/replay_path", np.stack([points[:-1], points[1:]], axis=1), colors=(240, 120, 0),
                thickness=3.0, thickness_units="screen")

    @property
    def replay_path(self) -> np.ndarray:
        """The drawn path of the last replay, ``(n, 3)``."""
        return self._drawn_path.astype(float)

    # -- hand-guiding ------------------------------------------------------------------------
    async def _check_connection(self, connection) -> None:
        """A WebSocket to the view opens (viser's event loop): close it unless ``admit`` lets it in.
        Viser has no public hook for this; its server's live connections carry the request."""
        socket_ = self._server._websock_server._live_connections.get(connection.client_id)
        headers = socket_.request.headers if socket_ is not None and socket_.request else {}
        refusal = self._admit(headers.get("Origin"), headers.get("Host"))
        if refusal is None and socket_ is not None:
            self._admitted.add(connection.client_id)
            return
        log.warning("3D view: refused a connection from %s: %s", headers.get("Origin"), refusal)
        if socket_ is not None:
            await socket_.close(4403, (refusal or "refused")[:120])

    async def _on_gizmo(self, event) -> None:
        """A client dragged the gizmo (viser's event loop: nothing that blocks)."""
        if event.client_id not in self._admitted:
            return  # another site's page (its connection is being closed)
        target = event.target
        with self._guide:
            if event.phase == "start":
                self._dragging = True
            elif event.phase == "update":
                self._target = (tuple(map(float, target.position)), wxyz_to_xyzw(target.wxyz))
            else:  # "end"
                self._dragging = False
            self._guide.notify_all()

    def _guide_loop(self) -> None:
        while True:
            with self._guide:
                while self._target is None and not self._stop.is_set():
                    self._guide.wait()
                if self._stop.is_set():
                    return
                position, orientation = self._target
                self._target = None
                self._guiding = True
            try:
                self._guide_to(position, orientation)
            except Exception as exc:  # noqa: BLE001 - hand-guiding must survive anything
                log.exception("3D view: hand-guiding failed")
                self._say(f"Hand-guiding failed: {exc!r}", error=True)
            finally:
                with self._guide:
                    self._guiding = self._target is not None

    def _guide_to(self, position: tuple[float, ...], orientation: tuple[float, ...]) -> None:
        speed = float(self._speed_handle.value) if self._speed_handle is not None else DEFAULT_GUIDE_SPEED
        try:
            record = self.robot_service.move_pose(position, orientation, speed, wait=False)
        except (MotionRefused, RobotBusy, EStopEngaged, RobotError, TimeoutError) as exc:
            self._refuse(str(exc))
            return
        while not record.done and not self._stop.is_set():
            time.sleep(0.01)
        if not record.done:
            return
        if record.error is not None:
            self._refuse(str(record.error))
        elif record.status != "completed":
            self._refuse(f"the motion ended {record.status}")
        else:
            self._say(f"Moved to ({', '.join(f'{v:.3f}' for v in position)}).")

    def _refuse(self, reason: str) -> None:
        """Say why; the gizmo goes back to the end effector once the drag ends (the draw loop
        puts it there as soon as no drag and no gizmo motion is left)."""
        log.info("3D view: hand-guiding refused: %s", reason)
        self._say(f"Refused: {reason}", error=True)

    def _say(self, text: str, error: bool = False) -> None:
        self.message = text
        if self._message_handle is not None:
            self._message_handle.content = f"{'⚠️ ' if error else ''}{_markdown_text(text)}"

    # -- what the view shows (for the API and tests) -------------------------------------------
    def snapshot(self) -> dict:
        """The scene as clients see it: the end-effector frame, each link's position, the steps'
        frames and labels, the replay path, the gizmo and the hand-guiding message."""
        if self._server is None:
            return {}
        return {
            "ee": {"position": tuple(map(float, self.ee_frame.position)),
                   "wxyz": tuple(map(float, self.ee_frame.wxyz))},
            "links": {link: tuple(map(float, handle.position)) for link, handle in self._links.items()},
            "meshes_loaded": self._meshes_loaded,
            "meshes": list(self._meshes),
            "demonstration_id": self.shown_demonstration,
            "steps": [{"name": frame.name, "label": label.text,
                       "position": tuple(map(float, frame.position)),
                       "wxyz": tuple(map(float, frame.wxyz))} for frame, label in self._step_handles],
            "replay_path": self.replay_path.tolist(),
            "replay_run_id": self._path_run,
            "gizmo": None if self.gizmo is None else {
                "position": tuple(map(float, self.gizmo.position)),
                "wxyz": tuple(map(float, self.gizmo.wxyz))},
            "guiding": self._guiding or self._dragging,
            "message": self.message,
        }


def step_label(step: dict) -> str:
    return f"{step['position'] + 1} {step['action']}"


def _markdown_text(text: str) -> str:
    return "".join(f"\\{c}" if c in "\\`*_{}[]<>()#+!|~" else c for c in text)


def _box_edges(lower, upper) -> np.ndarray:
    corners = np.array([[x, y, z] for x in (lower[0], upper[0]) for y in (lower[1], upper[1])
                        for z in (lower[2], upper[2])], np.float32)
    edges = [(a, b) for a in range(8) for b in range(a + 1, 8)
             if bin(a ^ b).count("1") == 1]  # corners that differ in one coordinate
    return np.stack([[corners[a], corners[b]] for a, b in edges])
