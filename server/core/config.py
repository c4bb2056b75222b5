"""Ground-station settings: one `BaseSettings` (environment prefix `BOTLAB_`), passed down.

Nothing here is instantiated at import time. `create_app(settings)` receives a `Settings`;
routes get it through the `get_settings` dependency (overridable in tests). Every field has a
default, a unit in its name or docstring, and a validator where a value would be unsafe.

Algorithm sections (SLAM, planning, guidance) are frozen dataclasses in their own packages
(`server/slam/config.py`, ...); the nodes read those, the server only supervises the nodes.
"""

from __future__ import annotations

import ipaddress
import logging
import os
import re
from pathlib import Path
from typing import Annotated

from pydantic import BaseModel, Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from botlab.channels import DEFAULT_LCM_URL
from botlab.cli import command
from botlab.nodes import NODE_JOIN

log = logging.getLogger(__name__)

REPO_ROOT = Path(__file__).resolve().parents[2]
GIB = 1024**3


def default_data_dir() -> Path:
    """Where the ground station keeps its data: `$XDG_DATA_HOME/botlab`, else
    `~/.local/share/botlab`."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "botlab"


DEFAULT_NODE_NAMES: tuple[str, ...] = ("slam", "planner+guidance+explorer")
"""The worker processes. SLAM runs alone: it uses the most CPU (its kernels release the GIL,
but a process of its own gets a core of its own) and its map survives a restart of the others.
The planner, guidance and the explorer share one process (`botlab node planner + guidance +
explorer`): one copy of numpy, scipy and numba's LLVM instead of three."""


RUN_DIR = "{run_dir}"
"""Replaced by this run's folder in a supervised node's command and args
(`server.app.node_specs`)."""


class NodeSpec(BaseModel):
    """One supervised worker process.

    Attributes:
        name: Name shown in the UI and used in `/api/nodes/{name}`; worker node names joined by
            `+` (`planner+guidance+explorer`) run those nodes in one process.
        command: Full argv (`{run_dir}` in it, or in `args`, is this run's folder). Empty
            means `python -m botlab.cli node NAME --lcm-url URL ARGS...`
            (`node A --lcm-url URL + B --lcm-url URL ...` for a joined name).
        args: Extra arguments appended to the default command (of a single node only: the nodes
            of a joined name take their options through `command`).
        autostart: Start it with the server.
    """

    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_\-]+(\+[A-Za-z0-9_\-]+)*$", max_length=80)]
    command: list[str] = Field(default_factory=list)
    args: list[str] = Field(default_factory=list)
    autostart: bool = True

    @model_validator(mode="after")
    def _args_of_one_node(self) -> NodeSpec:
        if self.args and not self.command and len(self.node_names) > 1:
            raise ValueError(f"node {self.name!r}: args apply to one node; give a command")
        return self

    @property
    def node_names(self) -> list[str]:
        """The worker nodes this process runs (the name, split at `+`)."""
        return self.name.split(NODE_JOIN)

    def argv(self, lcm_url: str, *, sim_time: bool = False) -> list[str]:
        """The argv to start this node with (`sim_time`: each worker node of the default
        command with `--sim-time`; a full `command` is taken as it is)."""
        if self.command:
            return [*self.command, *self.args]
        parts: list[str] = []
        clock = ["--sim-time"] if sim_time else []
        for node in self.node_names:
            parts += [*([NODE_JOIN] if parts else []), node, "--lcm-url", lcm_url, *clock]
        return command("node", *parts, *self.args)


LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1", "[::1]"})
"""Host names that always reach a server bound on loopback."""


def is_loopback(host: str) -> bool:
    """True when binding `host` keeps the server on this machine."""
    if host in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def default_nodes() -> list[NodeSpec]:
    """SLAM, and the planner, guidance and explorer in one process, on the server's bus."""
    return [NodeSpec(name=name) for name in DEFAULT_NODE_NAMES]


class Settings(BaseSettings):
    """Everything `botlab serve` can be told; env vars `BOTLAB_<FIELD>` override defaults."""

    model_config = SettingsConfigDict(env_prefix="BOTLAB_", frozen=True, extra="forbid")

    host: str = "127.0.0.1"
    """Address uvicorn binds. Loopback by default; off loopback the token is required."""
    token: str | None = None
    """The run's secret (`BOTLAB_TOKEN`); None: a random one per run (`server.core.security`)."""
    auth: bool = True
    """Require the token for control (and, off loopback, for reads); `--no-auth` turns it off,
    on loopback only."""
    allowed_hosts: list[str] = Field(default_factory=list)
    """Host names the server answers to beside the loopback names and the bound address
    (e.g. the machine's name for a dashboard opened from another computer; "*": any)."""
    allowed_origins: list[str] = Field(default_factory=list)
    """Origins (`http://host:port`) allowed beside the server's own (e.g. another app that
    embeds the dashboard)."""
    sim_time: bool = False
    """Run on the sim's clock (`SIM_CLOCK` of `botlab sim --publish-clock`), as ROS 2 nodes do
    under `use_sim_time`: the supervised worker nodes get `--sim-time`, and the server's own
    timeouts (stale poses, mission waypoints, re-sent plan requests) count sim seconds
    (`server.core.clock`)."""
    resume: bool = False
    """Resume the latest run's SLAM checkpoint instead of starting a fresh map (`--resume`)."""
    start_map: str | None = None
    """A saved map (by name) to start SLAM on in localization-only mode (`--map NAME`)."""
    checkpoint_period_s: Annotated[float, Field(gt=0, le=600)] = 2.0
    """SLAM writes its checkpoint this often (and on stop), s."""
    port: Annotated[int, Field(ge=1, le=65535)] = 8000
    """HTTP / websocket port."""
    viser_port: Annotated[int, Field(ge=1, le=65535)] = 8080
    """Port of the viser 3D view (server/feed/viz3d.py)."""
    viser_enabled: bool = True
    """Start the 3D view with the server when `server/feed/viz3d.py` exists."""
    lcm_url: str = DEFAULT_LCM_URL
    """LCM provider URL of the bot's bus."""
    web_dir: Path = REPO_ROOT / "web"
    """Folder served at `/` (the dashboard)."""

    supervise_nodes: bool = True
    """Start and supervise the worker nodes (`--no-nodes` turns it off)."""
    nodes: list[NodeSpec] = Field(default_factory=default_nodes)
    """Worker processes to supervise."""
    restart_on_crash: bool = True
    """Restart a node whose process exits while it should be running."""
    restart_backoff_initial_s: Annotated[float, Field(gt=0, le=60)] = 0.5
    """Delay before the first restart after a crash, s; doubles per crash."""
    restart_backoff_max_s: Annotated[float, Field(gt=0, le=600)] = 10.0
    """Largest restart delay, s."""
    restart_stable_s: Annotated[float, Field(gt=0)] = 10.0
    """A node running this long has its backoff reset, s."""
    startup_grace_s: Annotated[float, Field(ge=0, le=30)] = 0.5
    """A started process counts as running after this long alive, s."""
    stop_timeout_s: Annotated[float, Field(gt=0, le=60)] = 3.0
    """Wait after SIGTERM before SIGKILL, s."""
    log_tail_lines: Annotated[int, Field(ge=10, le=100_000)] = 400
    """Lines of stdout/stderr kept per node."""

    ws_pose_rate_hz: Annotated[float, Field(gt=0, le=200)] = 30.0
    """Largest rate of `pose` frames per source, Hz."""
    ws_status_rate_hz: Annotated[float, Field(gt=0, le=50)] = 5.0
    """Largest rate of `status` frames, Hz."""
    ws_wheels_rate_hz: Annotated[float, Field(gt=0, le=50)] = 10.0
    """Rate of `wheels` batches, Hz."""
    ws_rates_period_s: Annotated[float, Field(gt=0, le=60)] = 1.0
    """Period of `rates` frames, s."""
    ws_outbox_max_frames: Annotated[int, Field(ge=16, le=100_000)] = 512
    """Frames a client's outbox holds before its oldest queued frames are dropped."""

    trajectory_max_points: Annotated[int, Field(ge=10, le=10_000_000)] = 20_000
    """Trajectory points kept per source (oldest dropped)."""
    trajectory_min_step_m: Annotated[float, Field(ge=0)] = 0.02
    """A trajectory point is kept when the pose moved this far, m ..."""
    trajectory_min_turn_rad: Annotated[float, Field(ge=0)] = 0.05
    """... or turned this much, rad ..."""
    trajectory_max_gap_s: Annotated[float, Field(gt=0)] = 1.0
    """... or this much time passed, s."""
    wheel_buffer_samples: Annotated[int, Field(ge=10, le=1_000_000)] = 3000
    """Wheel telemetry samples kept (60 s at 50 Hz)."""

    map_occupied_logodds: Annotated[int, Field(ge=-127, le=127)] = 10
    """Cells above this log-odds are occupied in map.pgm / C-space."""
    map_free_logodds: Annotated[int, Field(ge=-127, le=127)] = -10
    """Cells below this log-odds are free in map.pgm."""
    cspace_robot_radius_m: Annotated[float, Field(gt=0, le=2)] | None = None
    """C-space overlay: cells this close to a wall are obstacle (1), m; None: the planner's
    `inflation_radius_m` (server/planning/config.py), so the overlay shows what it plans on."""
    cspace_clearance_m: Annotated[float, Field(ge=0, le=4)] | None = None
    """C-space overlay: cells closer than this to a wall (and not obstacle) are keep-away (2),
    m; None: the planner's `clearance_distance_m`."""
    cspace_occupied_logodds: Annotated[int, Field(ge=-127, le=127)] | None = None
    """C-space overlay: wall cells have log-odds above this; None: the planner's threshold."""

    max_vx_m_s: Annotated[float, Field(gt=0, le=5)] = 1.0
    """Largest teleop forward speed accepted, m/s."""
    max_wz_rad_s: Annotated[float, Field(gt=0, le=20)] = 6.0
    """Largest teleop turn rate accepted, rad/s."""

    mission_waypoint_timeout_s: Annotated[float, Field(gt=0)] = 300.0
    """A mission waypoint not reached in this long fails, s."""
    mission_goal_match_m: Annotated[float, Field(gt=0)] = 0.1
    """A guidance goal this close to the planned goal is the same goal, m."""
    mission_plan_retry_s: Annotated[float, Field(gt=0)] = 2.0
    """A mission's path request no planner answered is sent again after this long, s."""
    max_pending_missions: Annotated[int, Field(ge=1, le=10_000)] = 20
    """Missions waiting to run at most; one more is a 422."""
    max_waypoints: Annotated[int, Field(ge=1, le=10_000)] = 500
    """Waypoints in one mission at most; more is a 413."""
    max_body_bytes: Annotated[int, Field(ge=1024, le=100_000_000)] = 1_000_000
    """Largest REST request body, bytes; larger is a 413."""
    ws_max_message_bytes: Annotated[int, Field(ge=256, le=10_000_000)] = 65_536
    """Largest websocket text message from a client, bytes; larger gets an `error` frame."""

    data_dir: Path = Field(default_factory=default_data_dir)
    """Folder of the ground station's data: runs (SLAM checkpoints), saved maps, the missions
    database, recordings (`$XDG_DATA_HOME/botlab`, else `~/.local/share/botlab`); created when
    something is first written."""
    recordings_dir: Path | None = None
    """Folder of the recordings (`POST /api/recordings`); None: `data_dir / "recordings"`."""
    recordings_max_bytes: Annotated[int, Field(ge=1024 * 1024)] = 4 * GIB
    """Cap on the recordings folder, bytes: a recording stops cleanly (and an alert says so)
    before the folder would pass it, and none starts once it is reached."""
    recording_channels_regex: str = ".*"
    """Channels the server records (an LCM regex; ".*" is every channel)."""
    missions_kept: Annotated[int, Field(ge=10, le=10_000_000)] = 1000
    """Finished missions the missions database keeps (the newest; unfinished ones always)."""
    foxglove_enabled: bool = False
    """Serve the bus to Foxglove (WebSocket, read-only) in the server's lifespan."""
    foxglove_port: Annotated[int, Field(ge=0, le=65535)] = 8765
    """Port of the Foxglove WebSocket endpoint (on 127.0.0.1); 0: any free port."""
    foxglove_allowed_origins: list[str] = Field(
        default_factory=lambda: ["https://app.foxglove.dev"]
    )
    """Browser origins allowed on the Foxglove port beside loopback ones and `allowed_origins`
    (Foxglove's web app by default; its desktop app sends none)."""

    @field_validator("host")
    @classmethod
    def _check_host(cls, value: str) -> str:
        try:
            addr = ipaddress.ip_address(value)
        except ValueError:
            if value != "localhost":
                log.warning("host %r is not an IP address; binding it as given", value)
            return value
        if not addr.is_loopback:
            log.warning(
                "binding %s: the ground station is reachable from other machines; every request "
                "needs the token",
                value,
            )
        return value

    @model_validator(mode="after")
    def _auth_off_loopback(self) -> Settings:
        if not self.auth and not is_loopback(self.host):
            raise ValueError(
                f"auth cannot be turned off when binding {self.host}: other machines reach it"
            )
        if self.token is not None and len(self.token) < 8:
            raise ValueError("token must have at least 8 characters")
        return self

    @field_validator("lcm_url")
    @classmethod
    def _check_lcm_url(cls, value: str) -> str:
        if not value.startswith(("udpm://", "memq://", "file://")):
            raise ValueError(f"lcm_url {value!r} must start with udpm://, memq:// or file://")
        return value

    @field_validator("recording_channels_regex")
    @classmethod
    def _check_regex(cls, value: str) -> str:
        try:
            re.compile(value)
        except re.error as exc:
            raise ValueError(f"recording_channels_regex {value!r}: {exc}") from None
        return value

    @field_validator("nodes")
    @classmethod
    def _unique_names(cls, value: list[NodeSpec]) -> list[NodeSpec]:
        names = [n.name for n in value]
        if len(names) != len(set(names)):
            raise ValueError(f"node names must be unique: {names}")
        return value

    def recordings_folder(self) -> Path:
        """Where recordings go (`recordings_dir`, else `data_dir / "recordings"`)."""
        return self.recordings_dir or self.data_dir / "recordings"

    def supervised_nodes(self) -> list[NodeSpec]:
        """The nodes the supervisor manages (none with `supervise_nodes` off)."""
        return list(self.nodes) if self.supervise_nodes else []


def get_settings() -> Settings:
    """FastAPI dependency placeholder; `create_app` overrides it with the app's settings."""
    return Settings()
