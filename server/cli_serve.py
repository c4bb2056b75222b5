"""`botlab serve`: the ground station (dashboard, REST, websocket, node supervisor) on uvicorn."""

from __future__ import annotations

import argparse
import logging
import signal
import socket
import sys
from types import FrameType
from typing import Any

import pydantic
import uvicorn

from server.core.config import NodeSpec, Settings


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default=None, help="bind address (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=None, help="HTTP port (default 8000)")
    parser.add_argument("--lcm-url", default=None, help="LCM URL of the bot's bus")
    parser.add_argument("--viser-port", type=int, default=None, help="3D view port (8080)")
    parser.add_argument("--no-viser", action="store_true", help="do not start the 3D view")
    parser.add_argument(
        "--no-nodes", action="store_true", help="do not start SLAM / planner / guidance nodes"
    )
    parser.add_argument(
        "--nodes",
        default=None,
        help="comma-separated processes to supervise, + joins nodes into one process "
        "(default slam,planner+guidance+explorer)",
    )
    parser.add_argument("--web-dir", default=None, help="folder served at / (default web/)")
    parser.add_argument(
        "--foxglove", action="store_true", help="also serve the bus to Foxglove (WebSocket)"
    )
    parser.add_argument(
        "--foxglove-port", type=int, default=None, help="Foxglove WebSocket port (8765)"
    )
    parser.add_argument(
        "--recordings-dir", default=None, help="recordings folder (default DATA_DIR/recordings)"
    )
    parser.add_argument(
        "--data-dir",
        default=None,
        help="runs, maps, missions and recordings (default ~/.local/share/botlab)",
    )
    parser.add_argument(
        "--no-auth",
        action="store_true",
        help="no token for control (loopback only; Host and Origin checks stay)",
    )
    parser.add_argument(
        "--allowed-host",
        action="append",
        default=None,
        metavar="NAME",
        help="also answer to this Host name (e.g. the machine's name off loopback)",
    )
    parser.add_argument(
        "--resume", action="store_true", help="resume the latest run's SLAM map and pose"
    )
    parser.add_argument(
        "--sim-time",
        action="store_true",
        help="run on the sim's clock (SIM_CLOCK of `botlab sim --publish-clock`), as ROS 2's "
        "use_sim_time: the nodes get --sim-time, timeouts count sim seconds",
    )
    parser.add_argument(
        "--map", default=None, dest="start_map", help="localize on this saved map (by name)"
    )


def settings_from_args(args: argparse.Namespace, **extra: Any) -> Settings:
    """`Settings` from the environment, overridden by the options that were given."""
    overrides: dict[str, Any] = {}
    for option, field in (
        ("host", "host"),
        ("port", "port"),
        ("lcm_url", "lcm_url"),
        ("viser_port", "viser_port"),
        ("web_dir", "web_dir"),
        ("foxglove_port", "foxglove_port"),
        ("recordings_dir", "recordings_dir"),
        ("data_dir", "data_dir"),
        ("start_map", "start_map"),
        ("allowed_host", "allowed_hosts"),
    ):
        value = getattr(args, option, None)
        if value is not None:
            overrides[field] = value
    if getattr(args, "foxglove", False):
        overrides["foxglove_enabled"] = True
    if getattr(args, "no_viser", False):
        overrides["viser_enabled"] = False
    if getattr(args, "no_auth", False):
        overrides["auth"] = False
    if getattr(args, "resume", False):
        overrides["resume"] = True
    if getattr(args, "sim_time", False):
        overrides["sim_time"] = True
    if getattr(args, "nodes", None):
        overrides["nodes"] = [NodeSpec(name=n.strip()) for n in args.nodes.split(",") if n.strip()]
    if getattr(args, "no_nodes", False):
        overrides["nodes"] = []
    overrides.update(extra)
    return Settings(**overrides)


def serve(settings: Settings) -> int:
    """Run the app on uvicorn until interrupted (logs at the `botlab --log-level` level).

    With `settings.foxglove_enabled`, the app's lifespan also serves the bus to Foxglove,
    read-only, on 127.0.0.1 (`botlab.recording.foxglove_live`).
    """
    from server.app import create_app

    sockets = bind_ports(settings)
    if isinstance(sockets, str):
        sys.stderr.write(f"botlab serve: {sockets}\n")
        return 2

    if settings.foxglove_enabled:
        sys.stdout.write(f"  Foxglove:  ws://127.0.0.1:{settings.foxglove_port}\n")
        sys.stdout.flush()
    level = logging.getLevelName(logging.getLogger().getEffectiveLevel()).lower()
    config = uvicorn.Config(
        create_app(settings),
        host=settings.host,
        port=settings.port,
        log_level=level if level in ("debug", "info", "warning", "error", "critical") else "info",
        ws_ping_interval=20.0,
        ws_ping_timeout=20.0,
        ws_max_size=max(1 << 20, 4 * settings.ws_max_message_bytes),
    )
    quiet_polling(logging.getLogger("uvicorn.access"))
    server = _SignalledServer(config)
    try:
        server.run(sockets=[sockets])
    except KeyboardInterrupt:  # uvicorn shut down cleanly, then raised the Ctrl-C again
        pass
    finally:
        sockets.close()
    if server.stop_signal is not None:
        name = (
            "Ctrl-C"
            if server.stop_signal == signal.SIGINT
            else signal.Signals(server.stop_signal).name
        )
        sys.stderr.write(f"stopped ({name})\n")
    return 0


class _SignalledServer(uvicorn.Server):
    """uvicorn's server, remembering the signal that stopped it: the KeyboardInterrupt uvicorn
    raises again after a Ctrl-C does not always come out (asyncio's runner may take it as a
    cancel of a task that has already finished), so the message does not depend on it."""

    def __init__(self, config: uvicorn.Config) -> None:
        super().__init__(config)
        self.stop_signal: int | None = None

    def handle_exit(self, sig: int, frame: FrameType | None) -> None:
        if self.stop_signal is None:
            self.stop_signal = sig
        super().handle_exit(sig, frame)


class QuietPolling(logging.Filter):
    """Drops uvicorn's access lines of reads that went well (GET / HEAD answered below 400:
    the dashboard's and scripts' polling, several a second) unless the log level is DEBUG;
    commands (POST, PATCH, DELETE ...) and every refusal or error stay in the log."""

    def filter(self, record: logging.LogRecord) -> bool:
        args = record.args
        if not isinstance(args, tuple) or len(args) < 5:
            return True
        method, status = args[1], args[4]
        if method in ("GET", "HEAD") and isinstance(status, int) and status < 400:
            return logging.getLogger().isEnabledFor(logging.DEBUG)
        return True


def quiet_polling(logger: logging.Logger) -> None:
    """`QuietPolling` on `logger` (uvicorn's access log), once."""
    if not any(isinstance(f, QuietPolling) for f in logger.filters):
        logger.addFilter(QuietPolling())


def bind_ports(settings: Settings) -> socket.socket | str:
    """The HTTP socket, bound before anything starts (nodes included); or why it cannot be.

    The 3D view's port is only checked here (viser binds it itself): a second server started
    by mistake stops before it starts a second set of nodes on the bus.
    """
    family = socket.AF_INET6 if ":" in settings.host else socket.AF_INET
    http = socket.socket(family, socket.SOCK_STREAM)
    http.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        http.bind((settings.host, settings.port))
    except OSError as exc:
        http.close()
        return (
            f"port {settings.port} on {settings.host} is taken ({exc.strerror}): is another "
            "ground station running? (--port)"
        )
    if settings.viser_enabled:
        with socket.socket(family, socket.SOCK_STREAM) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                probe.bind((settings.host, settings.viser_port))
            except OSError as exc:
                http.close()
                return (
                    f"the 3D view's port {settings.viser_port} is taken ({exc.strerror}) "
                    "(--viser-port, --no-viser)"
                )
    http.set_inheritable(True)
    return http


def check_lcm(url: str) -> str | None:
    """None if an LCM handle opens on `url`, else a message saying what to do."""
    from botlab.bus import Bus

    try:
        Bus(url)
    except RuntimeError as exc:
        return (
            f"{exc}\nIs the address a multicast group (224.0.0.0/4) with a route to it? On one "
            "machine: "
            "sudo ip route add 224.0.0.0/4 dev lo (see docs/server.md, Troubleshooting)"
        )
    return None


def announce(settings: Settings, title: str) -> None:
    """Print the URLs to open; the dashboard's carries the token, like Jupyter's."""
    from server.app import dashboard_url

    host = "127.0.0.1" if settings.host in ("0.0.0.0", "::") else settings.host
    lines = [title, f"  dashboard: {dashboard_url(settings)}"]
    if settings.viser_enabled:
        lines.append(f"  3D view:   http://{host}:{settings.viser_port}/ (the dashboard links it)")
    lines.append(f"  REST docs: http://{host}:{settings.port}/docs")
    if settings.auth:
        lines.append("  scripts:   curl -H 'Authorization: Bearer TOKEN' (the token above)")
    sys.stdout.write("\n".join(lines) + "\nCtrl-C stops everything.\n")
    sys.stdout.flush()


def settings_problem(exc: pydantic.ValidationError) -> str:
    """A settings error in one line: what is wrong with which option (no traceback)."""
    parts = []
    for error in exc.errors():
        where = ".".join(str(p) for p in error.get("loc", ()))
        message = str(error.get("msg", "")).removeprefix("Value error, ")
        parts.append(f"{where}: {message}" if where else message)
    return "; ".join(parts)


def run(args: argparse.Namespace) -> int:
    from server.app import with_token

    try:
        settings = with_token(settings_from_args(args))
    except pydantic.ValidationError as exc:
        sys.stderr.write(f"botlab serve: {settings_problem(exc)}\n")
        return 2
    problem = check_lcm(settings.lcm_url)
    if problem is not None:
        sys.stderr.write(f"botlab serve: {problem}\n")
        return 2
    announce(settings, f"BotLab ground station on {settings.lcm_url}")
    return serve(settings)
