"""The 3D view: a viser server showing what the ground station knows, in the map frame.

The map is a textured plane on the floor (z = 0, the occupancy grid as an image), the robot a
small cylinder with axes at its best pose (SLAM, else odometry), the current scan a point cloud
at LIDAR height, the planned path and the trajectories line segments, the goal a marker. A click
on the floor sets a goal through `set_goal`, the same action `POST /api/goal` uses. The camera
starts framing the known part of the map (not the whole grid, filling the view along its
tighter side); each browser has its own *Fit map* (frames it again) and *Follow robot* (keeps
the robot in the middle as it drives), so one browser's choice never moves another's camera.

Usage: the app lifespan calls `start(settings, state, missions)` (below), which builds
`Viz3D(state, missions.set_goal, host=settings.host, port=settings.viser_port)` and starts it
(viser in its own thread, plus a refresh thread at `rate_hz`); at shutdown it calls `.stop()`.
Its goals, STOP and Clear goal are the mission control's, checked as the REST routes' are.

The viser client connects to `viz.url`; the dashboard links to it (`GET /api/state` reports
it as `viz3d_url`).

Access: viser 1.1.1 checks neither Origin nor a token (`ViserServer(host, port, label,
verbose)` is all it takes), so its port is gated here: while the server starts, its
`websockets` server is given a `process_request` that applies `server.core.security.judge` (Host,
Origin, token) to every HTTP request and websocket handshake before viser's own. The token
comes as the dashboard's cookie (cookies ignore ports), `?token=` (a page with one is
redirected without it, the cookie set) or a bearer header. A connection without the token may
watch on loopback; its clicks and buttons are refused (`Viz3D.controls`).
"""

from __future__ import annotations

import contextlib
import contextvars
import logging
import math
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from botlab.types import LidarScan, Pose2D
from server.core.security import AccessPolicy, cookie_header, judge
from server.station.state import Change, GroundState

log = logging.getLogger(__name__)

GoalSetter = Callable[[float, float, "float | None"], object]
"""`set_goal(x_m, y_m, theta_rad_or_None)`; raises (ValueError, HTTPException, ...) to refuse."""

LIDAR_HEIGHT_M = 0.1
"""Height of the scan point cloud above the floor (the MaeBot's RPLIDAR), m."""
WALL_HEIGHT_M = 0.15
"""Occupied cells are drawn as walls this high (a stack of points), m."""
WALL_LOGODDS = 30
"""Cells above this log-odds are walls in the 3D view."""
ROBOT_RADIUS_M = 0.05
ROBOT_HEIGHT_M = 0.08
CAMERA_ELEVATION_RAD = math.radians(48.0)
"""The camera looks down at the map from the south (-y) this far above the horizon."""
CAMERA_FOV_RAD = math.radians(50.0)
"""Vertical field of view the camera fit assumes (viser's default is about 50°)."""
MIN_VIEW_SPAN_M = 1.5
"""The fit frames at least this much (a map of a few cells, or none)."""

LIGHT_AMBIENT = 1.6
"""The 3D view's ambient light (three.js intensity): the floor's colours as the map has them."""
LIGHT_SUN = 1.0
"""Its directional light, from above a little south: the walls' sides shaded apart."""
_UNKNOWN_RGB = np.array([96, 102, 112], dtype=np.float64)
_FREE_RGB = np.array([226, 230, 236], dtype=np.float64)
_OCCUPIED_RGB = np.array([18, 20, 26], dtype=np.float64)
_SOURCE_RGB: dict[str, tuple[int, int, int]] = {
    "slam": (56, 189, 248),
    "odometry": (245, 158, 11),
    "truth": (34, 197, 94),
}
_SCAN_RGB = (244, 63, 94)
_WALL_RGB = (70, 82, 104)
_PATH_RGB = (167, 139, 250)
_GOAL_RGB = (250, 204, 21)


@dataclass(frozen=True)
class Viz3DConfig:
    """Options of the 3D view.

    Attributes:
        host: Address viser binds (loopback unless told otherwise).
        port: viser HTTP + websocket port (0: any free port; see `Viz3D.port`).
        rate_hz: Scene refresh rate, Hz (poses, scan, path; the map only when it changed).
        trajectory_max_segments: Segments drawn per trajectory (older points are thinned).
    """

    host: str = "127.0.0.1"
    port: int = 8080
    rate_hz: float = 5.0
    trajectory_max_segments: int = 2000


# -- pure helpers (numpy in, numpy out) ---------------------------------------------------------


def grid_image(cells: npt.NDArray[np.int8]) -> npt.NDArray[np.uint8]:
    """RGB image of an occupancy grid.

    Args:
        cells: (H, W) int8 log-odds, row 0 = lowest y (-127 free ... +127 occupied, 0 unknown).

    Returns:
        (H, W, 3) uint8, row 0 = lowest y: viser draws an image's row 0 at the plane's -y
        edge, so the grid needs no flip.
    """
    v = np.asarray(cells, dtype=np.float64)[..., None] / 127.0
    free = np.clip(-v, 0.0, 1.0)
    occ = np.clip(v, 0.0, 1.0)
    rgb = (
        _UNKNOWN_RGB
        + np.sqrt(free) * (_FREE_RGB - _UNKNOWN_RGB)
        + occ * (_OCCUPIED_RGB - _UNKNOWN_RGB)
    )
    return np.clip(np.rint(rgb), 0, 255).astype(np.uint8)


def floor_hit(
    ray_origin: tuple[float, float, float],
    ray_direction: tuple[float, float, float],
    floor_z_m: float = 0.0,
) -> tuple[float, float] | None:
    """Where a click ray meets the floor plane z = `floor_z_m`.

    Returns:
        (x, y) in metres, or None if the ray is parallel to the floor, points away from it
        or carries non-finite numbers.
    """
    o = np.asarray(ray_origin, dtype=np.float64)
    d = np.asarray(ray_direction, dtype=np.float64)
    if o.shape != (3,) or d.shape != (3,) or not (np.isfinite(o).all() and np.isfinite(d).all()):
        return None
    if abs(d[2]) < 1e-9:
        return None
    s = (floor_z_m - o[2]) / d[2]
    if s <= 0:
        return None
    p = o + s * d
    return float(p[0]), float(p[1])


def scan_points(
    scan: LidarScan, pose: Pose2D, z_m: float = LIDAR_HEIGHT_M
) -> npt.NDArray[np.float32]:
    """The scan's returns in the map frame.

    Args:
        scan: Ranges (m, 0 or non-finite = no return) and beam angles (rad, robot frame).
        pose: Pose the scan was taken at (map frame).
        z_m: Height of the points, m.

    Returns:
        (N, 3) float32, one row per valid return.
    """
    r = np.asarray(scan.ranges_m, dtype=np.float64)
    th = np.asarray(scan.thetas_rad, dtype=np.float64)
    ok = np.isfinite(r) & np.isfinite(th) & (r > 0)
    a = th[ok] + pose.theta
    out = np.empty((int(ok.sum()), 3), dtype=np.float32)
    out[:, 0] = pose.x + r[ok] * np.cos(a)
    out[:, 1] = pose.y + r[ok] * np.sin(a)
    out[:, 2] = z_m
    return out


def polyline_segments(
    xy: npt.NDArray[np.float64], z_m: float, max_segments: int | None = None
) -> npt.NDArray[np.float32]:
    """Line segments joining consecutive points.

    Args:
        xy: (N, 2) points, m.
        z_m: Height of the segments, m.
        max_segments: Thin the points (keeping the last) so at most this many segments remain.

    Returns:
        (max(N-1, 0), 2, 3) float32 start/end points, as `add_line_segments` wants.
    """
    pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if max_segments is not None and len(pts) > max_segments + 1:
        idx = np.unique(np.linspace(0, len(pts) - 1, max_segments + 1).round().astype(int))
        pts = pts[idx]
    if len(pts) < 2:
        return np.zeros((0, 2, 3), dtype=np.float32)
    seg = np.empty((len(pts) - 1, 2, 3), dtype=np.float32)
    seg[:, 0, :2] = pts[:-1]
    seg[:, 1, :2] = pts[1:]
    seg[:, :, 2] = z_m
    return seg


def wall_points(
    cells: npt.NDArray[np.int8],
    origin_x_m: float,
    origin_y_m: float,
    cell_size_m: float,
    *,
    threshold: int = WALL_LOGODDS,
    height_m: float = WALL_HEIGHT_M,
) -> npt.NDArray[np.float32]:
    """Occupied cells as stacks of points (cell centres, one layer per cell size up to `height_m`).

    Returns:
        (N * layers, 3) float32 in the map frame.
    """
    rows, cols = np.nonzero(np.asarray(cells) > threshold)
    layers = max(1, round(height_m / cell_size_m))
    xy = np.stack(
        [origin_x_m + (cols + 0.5) * cell_size_m, origin_y_m + (rows + 0.5) * cell_size_m], axis=1
    )
    out = np.empty((len(xy) * layers, 3), dtype=np.float32)
    for k in range(layers):
        out[k * len(xy) : (k + 1) * len(xy), :2] = xy
        out[k * len(xy) : (k + 1) * len(xy), 2] = (k + 0.5) * height_m / layers
    return out


Box = tuple[float, float, float, float]
"""(x0, y0, x1, y1), m, map frame."""


def known_box(
    cells: npt.NDArray[np.int8], origin_x_m: float, origin_y_m: float, cell_size_m: float
) -> Box | None:
    """The bounding box of the grid's known (non-zero) cells, or None when none is known."""
    rows = np.flatnonzero(np.asarray(cells).any(axis=1))
    cols = np.flatnonzero(np.asarray(cells).any(axis=0))
    if rows.size == 0:
        return None
    return (
        origin_x_m + float(cols[0]) * cell_size_m,
        origin_y_m + float(rows[0]) * cell_size_m,
        origin_x_m + float(cols[-1] + 1) * cell_size_m,
        origin_y_m + float(rows[-1] + 1) * cell_size_m,
    )


def camera_fit(
    box: Box | None, fov_rad: float = CAMERA_FOV_RAD, aspect: float = 16 / 9
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(position, look_at) of a camera that frames `box` from the south, 48° up.

    The camera stands as close as it can with every corner of the box inside its view (vertical
    field of view `fov_rad`, width / height `aspect`) and a 5 % margin, so the map fills the view
    along its tighter side; an unknown box frames `MIN_VIEW_SPAN_M` around the origin.
    """
    x0, y0, x1, y1 = box if box is not None else (-0.5, -0.5, 0.5, 0.5)
    if max(x1 - x0, y1 - y0) < MIN_VIEW_SPAN_M:
        cx, cy, half = (x0 + x1) / 2, (y0 + y1) / 2, MIN_VIEW_SPAN_M / 2
        x0, x1, y0, y1 = cx - half, cx + half, cy - half, cy + half
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    back_dir = (0.0, -math.cos(CAMERA_ELEVATION_RAD), math.sin(CAMERA_ELEVATION_RAD))
    tan_v = math.tan(fov_rad / 2) * 0.95
    tan_h = tan_v * max(aspect, 1e-3)
    corners = [(x, y) for x in (x0, x1) for y in (y0, y1)]

    def fits(distance: float) -> bool:
        eye = (cx + distance * back_dir[0], cy + distance * back_dir[1], distance * back_dir[2])
        forward = (-back_dir[0], -back_dir[1], -back_dir[2])
        up = (0.0, math.sin(CAMERA_ELEVATION_RAD), math.cos(CAMERA_ELEVATION_RAD))
        for x, y in corners:
            v = (x - eye[0], y - eye[1], -eye[2])
            depth = v[0] * forward[0] + v[1] * forward[1] + v[2] * forward[2]
            if depth <= 0:
                return False
            if abs(v[0]) / depth > tan_h:  # the right axis is +x
                return False
            if abs(v[0] * up[0] + v[1] * up[1] + v[2] * up[2]) / depth > tan_v:
                return False
        return True

    near, far = 0.05, 1000.0
    for _ in range(60):  # the closest distance that fits (bisection)
        mid = (near + far) / 2
        near, far = (near, mid) if fits(mid) else (mid, far)
    distance = far
    eye = (cx + distance * back_dir[0], cy + distance * back_dir[1], distance * back_dir[2])
    return eye, (cx, cy, 0.0)


def follow_camera(
    position: tuple[float, float, float],
    look_at: tuple[float, float, float],
    target_xy_m: tuple[float, float],
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """The camera moved (not turned) so that it looks at `target_xy_m` on the floor."""
    dx, dy = target_xy_m[0] - look_at[0], target_xy_m[1] - look_at[1]
    return (position[0] + dx, position[1] + dy, position[2]), (target_xy_m[0], target_xy_m[1], 0.0)


def yaw_wxyz(theta_rad: float) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) of a rotation by `theta_rad` about +z."""
    return (math.cos(theta_rad / 2), 0.0, 0.0, math.sin(theta_rad / 2))


# -- the gate on viser's port ---------------------------------------------------------------------

_handshake_authorized: contextvars.ContextVar[bool] = contextvars.ContextVar(
    "viz3d_handshake_authorized", default=False
)
"""Set by the gate during a websocket handshake; read by the connect callback, which viser's
handler calls in the same connection task."""


def gate_request(policy: AccessPolicy, connection: Any, request: Any) -> Any:
    """The answer to one request on viser's port: a refusal / redirect, or None to go on.

    Args:
        policy: The app's access policy (its cookie is the dashboard's).
        connection: The `websockets` server connection (to build responses).
        request: The `websockets.http11.Request` (path with query, headers).
    """
    headers = {k.lower(): v for k, v in request.headers.raw_items()}
    path, _, query = request.path.partition("?")
    kind = "websocket" if headers.get("upgrade", "").lower() == "websocket" else "http"
    verdict = judge(policy, kind=kind, method="GET", path=path, headers=headers, query_string=query)
    if verdict.status:
        log.info("3D view refused %s %s: %s", kind, path, verdict.reason)
        return connection.respond(verdict.status, verdict.reason + "\n")
    if verdict.redirect:
        response = connection.respond(302, "")
        response.headers["Location"] = verdict.redirect
        response.headers["Set-Cookie"] = cookie_header(policy)
        return response
    _handshake_authorized.set(verdict.authorized)
    return None


@contextlib.contextmanager
def gated_websockets(policy: AccessPolicy | None) -> Iterator[None]:
    """While viser starts its server: `websockets.asyncio.server.serve` with the gate first.

    viser calls `serve` once, from its own thread, while `ViserServer()` waits for it to bind;
    the original comes back when the block ends (nothing else in the process uses it).
    """
    if policy is None:
        yield
        return
    import websockets.asyncio.server as ws_server

    original = ws_server.serve

    def serve(*args: Any, process_request: Any = None, **kwargs: Any) -> Any:
        def check(connection: Any, request: Any) -> Any:
            refusal = gate_request(policy, connection, request)
            if refusal is not None:
                return refusal
            return None if process_request is None else process_request(connection, request)

        return original(*args, process_request=check, **kwargs)

    ws_server.serve = serve  # type: ignore[assignment,misc]
    try:
        yield
    finally:
        ws_server.serve = original  # type: ignore[misc]


# -- the viser adapter ---------------------------------------------------------------------------


class Viz3D:
    """The viser server and the thread that keeps its scene in step with `GroundState`."""

    def __init__(
        self,
        state: GroundState,
        set_goal: GoalSetter,
        config: Viz3DConfig | None = None,
        *,
        stop: Callable[[], object] | None = None,
        cancel_goal: Callable[[], object] | None = None,
        access: AccessPolicy | None = None,
        **options: Any,
    ) -> None:
        """Build the view (nothing runs until `start`).

        Args:
            state: The ground state to show (read only).
            set_goal: The action behind `POST /api/goal`, called on a floor click.
            config: Options; keyword `options` (host, port, rate_hz, ...) override its fields.
            stop: The action behind `POST /api/stop` (a STOP button in the view's panel).
            cancel_goal: The action behind `DELETE /api/goal` (a "Clear goal" button).
            access: The app's access policy: viser's port is gated by it (None: open, for
                tests of the scene alone).
        """
        base = config or Viz3DConfig()
        self.config = Viz3DConfig(**{**base.__dict__, **options})
        if not self.config.rate_hz > 0 or self.config.trajectory_max_segments < 1:
            raise ValueError(
                f"3D view: rate_hz must be > 0 and trajectory_max_segments >= 1: {self.config}"
            )
        self.state = state
        self.set_goal = set_goal
        self.stop_action = stop
        self.cancel_goal = cancel_goal
        self.access = access
        self.controls: set[int] = set()
        """Client ids that presented the token: only their clicks and buttons act."""
        self.refused = 0
        """Clicks and button presses refused for want of the token."""
        self.show = {"scan": True, "walls": True, "trajectory": True, "path": True}
        """Layer visibility, switched from the view's panel."""
        self.following: set[int] = set()
        """The clients whose camera follows the robot (each browser's *Follow robot*)."""
        self._fitted = False
        self._pose_text: Any = None
        self._server: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._map_version = -1
        self._scan_t: float | None = None
        self._path_key: tuple[Any, ...] | None = None
        self._goal_key: Pose2D | bool | None = False
        self._traj_key: dict[str, tuple[int, int, Any]] = {}
        self._robot: Any = None
        self.clicks = 0
        self.refreshes = 0
        self.passes = 0
        """Passes of the refresh thread (a pass refreshes the scene only if a client watches)."""

    @classmethod
    def from_settings(
        cls, settings: Any, state: GroundState, set_goal: GoalSetter, **actions: Any
    ) -> Viz3D:
        """The view as `server.core.config.Settings` asks: `host`, `viser_port`."""
        return cls(state, set_goal, host=settings.host, port=settings.viser_port, **actions)

    @property
    def port(self) -> int:
        """The port viser bound (differs from the configured one for port 0 or a busy port)."""
        if self._server is None:
            return self.config.port
        return int(self._server.get_port())

    @property
    def url(self) -> str:
        """`http://HOST:PORT` of the viser client (what the dashboard links to)."""
        host = self.config.host
        shown = f"[{host}]" if ":" in host else host
        return f"http://{shown}:{self.port}"

    def start(self) -> None:
        """Start viser (its own thread) and the refresh thread."""
        import viser

        with gated_websockets(self.access):
            self._server = viser.ViserServer(
                host=self.config.host, port=self.config.port, verbose=False
            )
        self._server.gui.configure_theme(dark_mode=True, show_share_button=False)
        self._build_scene()
        self._build_panel()
        self._server.scene.on_click()(self._on_click)
        self._server.on_client_connect(self._note_authorized)
        self._server.on_client_connect(self._on_connect)
        self._server.on_client_disconnect(lambda client: self.controls.discard(client.client_id))
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="viz3d", daemon=True)
        self._thread.start()
        self.state.subscribe(self._on_state)
        log.info("3D view at %s", self.url)

    def stop(self) -> None:
        """Stop the refresh thread and viser; safe to call twice."""
        self.state.unsubscribe(self._on_state)
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None
        if self._server is not None:
            self._server.stop()
            self._server = None

    # -- internals ---------------------------------------------------------------------------

    def _on_state(self, change: Change, _detail: str | None) -> None:
        if change in (Change.MAP, Change.PATH, Change.GOAL):
            self._wake.set()

    def _run(self) -> None:
        period_s = 1.0 / self.config.rate_hz
        watched = False
        while not self._stop.is_set():
            self.passes += 1
            # Nobody watching: nothing is drawn (no image, no point clouds for nobody). The
            # first client then gets every layer afresh, as after a layer toggle.
            if self._server is not None and self._server.get_clients():
                if not watched:
                    self._force_redraw()
                    watched = True
                try:
                    self.refresh()
                except Exception:  # a bad frame must not end the view
                    log.exception("3D view refresh failed")
            else:
                watched = False
            self._wake.wait(period_s)
            self._wake.clear()

    def _build_scene(self) -> None:
        scene = self._server.scene
        scene.set_up_direction("+z")
        # lit by lights of its own: viser's default environment map is an HDRI the browser
        # fetches, and offline (a lab without internet, the tests) the scene then starts almost
        # black (the free floor, RGB 226, drawn at about 28)
        scene.configure_environment_map(None)
        scene.configure_default_lights(enabled=False, cast_shadow=False)
        scene.add_light_ambient("/light/ambient", intensity=LIGHT_AMBIENT)
        scene.add_light_directional(
            "/light/sun", intensity=LIGHT_SUN, wxyz=(math.cos(0.3), math.sin(0.3), 0.0, 0.0)
        )
        scene.add_grid(
            "/grid",
            width=12.0,
            height=12.0,
            cell_size=0.5,
            section_size=1.0,
            cell_color=(48, 54, 64),
            section_color=(80, 90, 104),
            plane="xy",
            position=(0.0, 0.0, -0.002),
        )
        # axes and a marker larger than the robot itself: in view from a fitted camera over a
        # whole maze (the 5 cm body alone is a speck)
        self._robot = scene.add_frame("/robot", axes_length=0.3, axes_radius=0.012, visible=False)
        scene.add_cylinder(
            "/robot/body",
            radius=ROBOT_RADIUS_M,
            height=ROBOT_HEIGHT_M,
            color=_SOURCE_RGB["slam"],
            wxyz=(math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0),
            position=(0.0, 0.0, ROBOT_HEIGHT_M / 2),
        )

    def _build_panel(self) -> None:
        gui = self._server.gui
        gui.add_markdown("**BotLab 3D view** · click the floor to send the robot there")
        self._pose_text = gui.add_text("Pose", "—", disabled=True)
        if self.stop_action is not None:
            stop_button = gui.add_button("STOP", color="red")
            stop_button.on_click(lambda _event: self._call(self.stop_action))  # open, as /api/stop
        if self.cancel_goal is not None:
            clear = gui.add_button("Clear goal")
            clear.on_click(lambda event: self._call(self.cancel_goal, event))
        with gui.add_folder("Layers"):
            for name in self.show:
                box = gui.add_checkbox(name.capitalize(), True)
                box.on_update(self._layer_toggle(name, box))

    def _layer_toggle(self, name: str, box: Any) -> Callable[[Any], None]:
        def toggle(_event: Any) -> None:
            self.show[name] = bool(box.value)
            self._force_redraw()

        return toggle

    def _force_redraw(self) -> None:
        """Send every layer again on the next refresh (its visibility may have changed)."""
        self._map_version = -1
        self._scan_t = None
        self._path_key = None
        self._traj_key.clear()
        self.refreshes = 0  # the next refresh redraws the traces too
        self._wake.set()

    def may_control(self, event: Any) -> bool:
        """The event's client presented the token (always, with no access policy or auth off).

        A refused event is counted and its client told why."""
        if self.access is None or not self.access.auth:
            return True
        if getattr(event, "client_id", None) in self.controls:
            return True
        self.refused += 1
        _notify(event, "Read-only view", "open the 3D view from the dashboard (with the token)")
        return False

    def _call(self, action: Callable[[], object] | None, event: Any = None) -> None:
        if action is None or (event is not None and not self.may_control(event)):
            return
        try:
            action()
        except Exception:  # a refused action must not break the view
            log.exception("3D view action failed")

    async def _note_authorized(self, client: Any) -> None:
        """Remember a client whose handshake presented the token.

        Async on purpose: viser awaits async connect callbacks in the connection's own tasks,
        which inherit the handshake's context (sync ones run on a thread pool, which does not).
        """
        if _handshake_authorized.get():
            self.controls.add(int(client.client_id))

    def known_box(self) -> Box | None:
        """The known part of the current map (None before a map, or on a blank one)."""
        layer = self.state.map_layer()
        if layer is None:
            return None
        return known_box(layer.cells, layer.origin_x_m, layer.origin_y_m, layer.cell_size_m)

    def _build_camera_panel(self, client: Any) -> None:
        """This browser's own camera folder: *Fit map* and *Follow robot* move its camera only
        (another browser's choice never changes this one's)."""
        client_id = int(client.client_id)
        with client.gui.add_folder("Camera"):
            fit = client.gui.add_button("Fit map")
            fit.on_click(lambda _event: self._fit(client))
            follow = client.gui.add_checkbox("Follow robot", False)

            def on_follow(_event: Any) -> None:
                if follow.value:
                    self.following.add(client_id)
                    self._wake.set()
                else:
                    self.following.discard(client_id)

            follow.on_update(on_follow)

    def _fit(self, client: Any) -> None:
        aspect = float(getattr(client.camera, "aspect", 0.0) or 16 / 9)
        position, look_at = camera_fit(self.known_box(), aspect=aspect)
        client.camera.up_direction = (0.0, 0.0, 1.0)
        with client.atomic():
            client.camera.position = position
            client.camera.look_at = look_at

    def fit_cameras(self) -> None:
        """Frame the known map in every client's camera."""
        if self._server is None:
            return
        for client in self._server.get_clients().values():
            self._fit(client)

    def _on_connect(self, client: Any) -> None:
        """A new client's camera frames the known map from the south (-y), 48° up; it gets
        its own camera controls."""
        self._build_camera_panel(client)
        self._fit(client)
        self._wake.set()  # draw the scene for it now

    def _follow(self) -> None:
        best = self.state.best_pose()
        if best is None or self._server is None:
            return
        pose = best[1]
        clients = self._server.get_clients()
        self.following &= set(clients)  # those gone
        for client_id in sorted(self.following):
            cam = clients[client_id].camera
            position, look_at = follow_camera(
                tuple(cam.position), tuple(cam.look_at), (pose.x, pose.y)
            )
            if math.hypot(look_at[0] - cam.look_at[0], look_at[1] - cam.look_at[1]) < 0.01:
                continue
            with clients[client_id].atomic():
                cam.position = position
                cam.look_at = look_at

    def _on_click(self, event: Any) -> None:
        hit = floor_hit(tuple(event.ray_origin), tuple(event.ray_direction))
        if hit is None or not self.may_control(event):
            return
        self.clicks += 1
        x, y = hit
        try:
            self.set_goal(x, y, None)
        except Exception as err:  # the goal action refuses with a reason; show it
            detail = getattr(err, "detail", None) or str(err)
            log.info("3D view goal (%.2f, %.2f) refused: %s", x, y, detail)
            _notify(event, "Goal refused", str(detail))
            return
        _notify(event, "Goal set", f"x {x:.2f} m, y {y:.2f} m")
        self._wake.set()

    def refresh(self) -> None:
        """Push what changed since the last call to the scene (called by the refresh thread)."""
        if self._server is None:
            return
        self.refreshes += 1
        scene = self._server.scene
        self._refresh_map(scene)
        self._refresh_robot()
        if self.following:
            self._follow()
        self._refresh_scan(scene)
        self._refresh_path(scene)
        self._refresh_goal(scene)
        if self.refreshes % max(1, round(self.config.rate_hz)) == 1 or self.config.rate_hz < 1:
            self._refresh_trajectories(scene)  # about 1 Hz: traces grow slowly

    def _refresh_map(self, scene: Any) -> None:
        layer = self.state.map_layer()
        if layer is None or layer.version == self._map_version:
            return
        self._map_version = layer.version
        if not self._fitted and self.known_box() is not None:
            self._fitted = True  # the first known map: frame it for those who came before
            self.fit_cameras()
        h, w = layer.cells.shape
        width_m, height_m = w * layer.cell_size_m, h * layer.cell_size_m
        scene.add_image(
            "/map",
            grid_image(layer.cells),
            width_m,
            height_m,
            format="png",
            position=(layer.origin_x_m + width_m / 2, layer.origin_y_m + height_m / 2, 0.0),
            cast_shadow=False,
            receive_shadow=False,
        )
        walls = wall_points(layer.cells, layer.origin_x_m, layer.origin_y_m, layer.cell_size_m)
        scene.add_point_cloud(
            "/walls",
            walls,
            _WALL_RGB,
            point_size=layer.cell_size_m * 1.1,
            point_shape="square",
            point_shading="flat",
            visible=self.show["walls"],
        )

    def _refresh_robot(self) -> None:
        best = self.state.best_pose()
        if best is None or self._robot is None:
            return
        source, pose = best
        if self._pose_text is not None:
            text = (
                f"x {pose.x:.2f} m  y {pose.y:.2f} m  θ {math.degrees(pose.theta):.0f}° ({source})"
            )
            if self._pose_text.value != text:
                self._pose_text.value = text
        self._robot.position = (pose.x, pose.y, 0.0)
        self._robot.wxyz = yaw_wxyz(pose.theta)
        self._robot.visible = True

    def _refresh_scan(self, scene: Any) -> None:
        latest = self.state.latest_scan()
        if latest is None:
            return
        scan, pose = latest
        if scan.t == self._scan_t:
            return
        self._scan_t = scan.t
        if pose is None:
            best = self.state.best_pose()
            if best is None:
                return
            pose = best[1]
        pts = scan_points(scan, pose)
        scene.add_point_cloud(
            "/scan",
            pts,
            _SCAN_RGB,
            point_size=0.025,
            point_shape="circle",
            visible=self.show["scan"],
        )

    def _refresh_path(self, scene: Any) -> None:
        path = self.state.current_path()
        key = tuple((p.x, p.y) for p in path)
        if key == self._path_key:
            return
        self._path_key = key
        seg = polyline_segments(np.array(key, dtype=np.float64).reshape(-1, 2), 0.02)
        if len(seg) == 0:
            scene.add_line_segments(
                "/path", np.zeros((1, 2, 3), np.float32), _PATH_RGB, visible=False
            )
            return
        scene.add_line_segments("/path", seg, _PATH_RGB, thickness=0.02, visible=self.show["path"])

    def _refresh_goal(self, scene: Any) -> None:
        goal = self.state.current_goal()
        if goal == self._goal_key:
            return
        self._goal_key = goal
        if goal is None:
            scene.add_frame("/goal", visible=False)
            return
        scene.add_frame(
            "/goal",
            axes_length=0.3,
            axes_radius=0.012,
            origin_radius=0.06,
            origin_color=_GOAL_RGB,
            position=(goal.x, goal.y, 0.0),
            wxyz=yaw_wxyz(goal.theta if math.isfinite(goal.theta) else 0.0),
        )

    def _refresh_trajectories(self, scene: Any) -> None:
        for source, rgb in _SOURCE_RGB.items():
            with self.state.lock:
                points = self.state.trajectory(source)  # type: ignore[arg-type]
                revision = self.state.trajectories[source].revision  # type: ignore[index]
            # a full deque keeps its length; a correction (loop closure) redraws it all
            key = (revision, len(points), points[-1] if points else None)
            if key == self._traj_key.get(source):
                continue
            self._traj_key[source] = key
            # thin before converting: a full trajectory holds 20 000 points per source
            n_max = self.config.trajectory_max_segments + 1
            if len(points) > n_max:
                idx = np.linspace(0, len(points) - 1, n_max).round().astype(int)
                points = [points[i] for i in idx]
            xy = np.array([(p[1], p[2]) for p in points], dtype=np.float64).reshape(-1, 2)
            seg = polyline_segments(xy, 0.01)
            if len(seg):
                scene.add_line_segments(
                    f"/trajectory/{source}",
                    seg,
                    rgb,
                    thickness=0.012,
                    visible=self.show["trajectory"],
                )


def _notify(event: Any, title: str, body: str) -> None:
    client = getattr(event, "client", None)
    if client is None:
        return
    try:
        client.add_notification(title, body, auto_close_seconds=3.0)
    except Exception:  # notifications are cosmetic
        log.debug("notification failed", exc_info=True)


def start(
    settings: Any, state: GroundState, missions: Any, access: AccessPolicy | None = None
) -> Viz3D:
    """The app lifespan's hook: the 3D view on `settings.viser_port`, goals via `missions`.

    Args:
        settings: `server.core.config.Settings` (`host`, `viser_port`).
        state: The app's `GroundState`.
        missions: The app's `server.control.mission_control.MissionControl`; a floor click calls
            `missions.set_goal(x, y, None)`, as `POST /api/goal` does.
        access: The app's access policy (`server.core.security`), which gates viser's port.

    Returns:
        The running view; the lifespan calls its `stop()` at shutdown.
    """
    viz = Viz3D.from_settings(
        settings,
        state,
        missions.set_goal,
        stop=missions.stop,
        cancel_goal=missions.cancel_goal,
        access=access,
    )
    viz.start()
    return viz
