"""`make container-check`: build the image, run docker/compose.yaml, drive the fake bot to a goal.

    python3 docker/check.py [--base IMAGE] [--goal X Y] [--keep]

With whichever container engine works here (Docker with its compose plugin or docker-compose;
else Debian's podman with podman-compose, installed with apt when missing), it

1. picks the base: `--base` (or BASE=), else python:3.11-slim if the engine has it or can pull
   it, else a stand-in made from Debian's packages (`debootstrap` bookworm, Python 3.11, the
   host's CA bundle and pip configuration copied in so the build's downloads go through the
   same proxy as the host's), imported as localhost/botlab-base:bookworm and kept;
2. builds the image (the layer cache makes a rebuild after a source change short);
3. checks the image: SLAM's kernels there and fresh, not running as root, lcm importable;
4. starts both services on free ports and a private LCM bus, waits for `/api/state`, reads
   the dashboard URL with its token from `compose logs server`, posts a goal with the token and
   waits until SLAM puts the robot there and guidance reports it reached, runs `botlab health`
   in the server's container;
5. stops and removes the containers and volumes it started (images stay, for the cache).

Podman that cannot start containers as configured (here: crun without cgroups v2, limits it
may not raise) is retried with runc, cgroupfs and no default ulimits (a containers.conf of
its own in artifacts/container, given through CONTAINERS_CONF; the system's stays as it is).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")
ROOT = Path(__file__).resolve().parents[1]
WORK = ROOT / "artifacts" / "container"
DEFAULT_BASE = "python:3.11-slim"
STAND_IN_BASE = "localhost/botlab-base:bookworm"
IMAGE = "localhost/botlab:latest"
PODMAN_COMPOSE = "podman-compose==1.6.0"
"""Tested with Debian bookworm's podman 4.3.1."""
COMPOSE_FILE = ROOT / "docker" / "compose.yaml"
CA_BUNDLE = Path("/etc/ssl/certs/ca-certificates.crt")
GOAL_XY = (2.475, 2.475)
"""In the maze, two corridors from the start cell (bench/maze.py crosses to 4.725, 4.725)."""
GOAL_TOLERANCE_M = 0.15
COMPAT_CONF = """\
# podman on this machine: crun needs cgroups v2 ("cgroups in hybrid mode not supported") and
# neither runtime may raise RLIMIT_NOFILE (written by docker/check.py).
[containers]
default_ulimits = []

[engine]
runtime = "runc"
cgroup_manager = "cgroupfs"
"""


def log(message: str) -> None:
    sys.stdout.write(f"[container-check] {message}\n")
    sys.stdout.flush()


def run(
    cmd: Sequence[str],
    *,
    check: bool = True,
    capture: bool = False,
    env: dict[str, str] | None = None,
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        list(cmd), check=check, text=True, capture_output=capture, env=env, cwd=ROOT
    )


def apt_install(*packages: str) -> None:
    """Debian's packages, as root or with sudo (as `make chromium` installs chromium)."""
    missing = [p for p in packages if shutil.which(p.split(":")[0]) is None]
    if not missing:
        return
    log(f"installing {' '.join(missing)} with apt")
    sudo = [] if os.geteuid() == 0 else ["sudo"]
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    run([*sudo, "apt-get", "update", "-qq"], env=env)
    run([*sudo, "apt-get", "install", "-y", "-qq", *missing], env=env, capture=True)


@dataclass
class Engine:
    """A container engine and its compose tool."""

    name: str
    compose: list[str]
    env: dict[str, str] = field(default_factory=lambda: dict(os.environ))

    def __call__(
        self, *args: str, check: bool = True, capture: bool = False
    ) -> subprocess.CompletedProcess[str]:
        return run([self.name, *args], check=check, capture=capture, env=self.env)

    def compose_run(
        self, project: str, env: dict[str, str], *args: str, capture: bool = False
    ) -> subprocess.CompletedProcess[str]:
        cmd = [*self.compose, "-p", project, "-f", str(COMPOSE_FILE), *args]
        return run(cmd, capture=capture, env={**self.env, **env})

    def has_image(self, image: str) -> bool:
        return self("image", "inspect", image, check=False, capture=True).returncode == 0


def find_engine() -> Engine:
    """Docker if its daemon answers, else podman (installed with apt if missing)."""
    if (
        shutil.which("docker")
        and run(["docker", "info"], check=False, capture=True).returncode == 0
    ):
        if run(["docker", "compose", "version"], check=False, capture=True).returncode == 0:
            return Engine("docker", ["docker", "compose"])
        if shutil.which("docker-compose"):
            return Engine("docker", ["docker-compose"])
        raise SystemExit("docker answers but has no compose (the plugin or docker-compose)")
    apt_install("podman")
    return Engine("podman", podman_compose())


def compose_version(text: str) -> tuple[int, ...]:
    """podman-compose's version from what `podman-compose --version` prints ((0,): none)."""
    found = re.search(r"podman-compos(?:e|er) version:?\s+(\d+)\.(\d+)\.(\d+)", text)
    return tuple(int(g) for g in found.groups()) if found else (0,)


def podman_compose() -> list[str]:
    """podman-compose: Debian's if it is 1.0.4 or later, else PODMAN_COMPOSE from PyPI.

    Debian bookworm's 1.0.3 gives a host-network service the project's network as well, and
    podman refuses that ("cannot set multiple networks without bridge network mode"; fixed
    in 1.0.4, containers/podman-compose#1186), so it cannot run docker/compose.yaml.
    """
    if shutil.which("podman-compose"):
        out = run(["podman-compose", "--version"], check=False, capture=True)
        if compose_version(out.stdout) >= (1, 0, 4):
            return ["podman-compose"]
    tools = WORK / "tools"
    if not (tools / "bin" / "podman-compose").exists():
        log(f"podman-compose here is older than 1.0.4: installing {PODMAN_COMPOSE} in {tools}")
        run([sys.executable, "-m", "venv", str(tools)])
        run([str(tools / "bin" / "pip"), "install", "--quiet", PODMAN_COMPOSE])
    return [str(tools / "bin" / "podman-compose")]


def podman_starts(engine: Engine, image: str) -> subprocess.CompletedProcess[str]:
    return engine("run", "--rm", "--network", "host", image, "true", check=False, capture=True)


def fit_podman(engine: Engine, image: str) -> None:
    """Podman as configured, or with the compatible containers.conf if that cannot start one."""
    first = podman_starts(engine, image)
    if first.returncode == 0:
        return
    apt_install("runc")
    WORK.mkdir(parents=True, exist_ok=True)
    conf = WORK / "containers.conf"
    conf.write_text(COMPAT_CONF)
    engine.env["CONTAINERS_CONF"] = str(conf)
    second = podman_starts(engine, image)
    if second.returncode != 0:
        raise SystemExit(
            f"podman cannot start a container:\n{first.stderr}\nwith {conf}:\n{second.stderr}"
        )
    log(f"podman as configured could not start a container ({first.stderr.strip()[-160:]});")
    log(f"  using {conf.relative_to(ROOT)} (runc, cgroupfs, no default ulimits)")


def debian_mirror(apt: Path = Path("/etc/apt")) -> str | None:
    """The Debian mirror the host's apt uses for bookworm (None: debootstrap's default)."""
    sources = apt / "sources.list.d" / "debian.sources"
    if sources.exists():
        for stanza in sources.read_text().split("\n\n"):
            fields = dict(
                line.split(":", 1) for line in stanza.splitlines() if re.match(r"^\w[\w-]*:", line)
            )
            suites = fields.get("Suites", "").split()
            if "bookworm" in suites and fields.get("URIs"):
                return fields["URIs"].split()[0]
    listing = apt / "sources.list"
    if listing.exists():
        for line in listing.read_text().splitlines():
            parts = line.split()
            if len(parts) >= 3 and parts[0] == "deb" and parts[2] == "bookworm":
                return parts[1]
    return None


def host_pip_conf() -> str:
    """The pip configuration for the stand-in: the host's, or one that trusts the bundle."""
    for path in (Path("/etc/pip.conf"), Path("/etc/xdg/pip/pip.conf")):
        if path.exists():
            return path.read_text()
    return f"[global]\ncert = {CA_BUNDLE}\n"


def build_stand_in_base(engine: Engine) -> None:
    """A Debian bookworm root with Python 3.11 and apt, imported as STAND_IN_BASE."""
    apt_install("debootstrap")
    include = "python3,python3-venv,python-is-python3,ca-certificates"
    mirror = debian_mirror()
    log(f"building the stand-in base {STAND_IN_BASE} with debootstrap ({mirror or 'default'})")
    with tempfile.TemporaryDirectory(dir=WORK) as tmp:
        rootfs = Path(tmp) / "rootfs"
        cmd = ["debootstrap", "--variant=minbase", f"--include={include}", "bookworm", str(rootfs)]
        if mirror:
            cmd.append(mirror)
        out = run(cmd, check=False, capture=True)
        if out.returncode != 0:
            raise SystemExit(f"debootstrap failed:\n{out.stdout[-3000:]}{out.stderr[-3000:]}")
        for cache in ("var/cache/apt/archives", "var/lib/apt/lists"):
            for item in (rootfs / cache).glob("*"):
                if item.is_file():
                    item.unlink()
        # the host's CA bundle (it trusts the proxy the downloads go through), kept across
        # an update-ca-certificates in the build, and pip pointed at it
        shutil.copyfile(CA_BUNDLE, rootfs / "etc/ssl/certs/ca-certificates.crt")
        local_ca = rootfs / "usr/local/share/ca-certificates/host-bundle.crt"
        local_ca.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(CA_BUNDLE, local_ca)
        (rootfs / "etc/pip.conf").write_text(host_pip_conf())
        tar = subprocess.Popen(["tar", "-C", str(rootfs), "-c", "."], stdout=subprocess.PIPE)
        changes = ["--change", "ENV LANG=C.UTF-8", "--change", 'CMD ["python3"]']
        imported = subprocess.run(
            [engine.name, "import", *changes, "-", STAND_IN_BASE],
            stdin=tar.stdout,
            env=engine.env,
            capture_output=True,
            text=True,
        )
        tar.wait()
        if imported.returncode != 0 or tar.returncode != 0:
            raise SystemExit(f"import of the stand-in base failed:\n{imported.stderr}")


def pick_base(engine: Engine, wanted: str | None) -> str:
    if wanted:
        return wanted
    if engine.has_image(DEFAULT_BASE):
        return DEFAULT_BASE
    pulled = engine("pull", DEFAULT_BASE, check=False, capture=True)
    if pulled.returncode == 0:
        return DEFAULT_BASE
    log(f"{DEFAULT_BASE} cannot be pulled ({pulled.stderr.strip().splitlines()[-1][-160:]})")
    if not engine.has_image(STAND_IN_BASE):
        t0 = time.monotonic()
        build_stand_in_base(engine)
        log(f"built the stand-in base in {time.monotonic() - t0:.0f} s")
    return STAND_IN_BASE


def build_image(engine: Engine, base: str, image: str = IMAGE) -> float:
    """Build `image` from docker/Dockerfile on `base`; returns the seconds it took."""
    args = ["build", "-f", "docker/Dockerfile", "-t", image, "--build-arg", f"BASE={base}"]
    if engine.name == "podman":
        args += ["--network", "host"]  # the build's downloads take the host's route
    log(f"{engine.name} {' '.join(args)} . (output in artifacts/container/build.log)")
    t0 = time.monotonic()
    with (WORK / "build.log").open("w") as build_log:
        proc = subprocess.Popen(
            [engine.name, *args, "."],
            cwd=ROOT,
            env=engine.env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        assert proc.stdout is not None
        tail: list[str] = []
        for line in proc.stdout:
            build_log.write(line)
            tail = [*tail[-40:], line]
            if re.match(
                r"^\[\d+/\d+\] STEP \d+/\d+: (FROM|RUN|COPY)|^#\d+ \[.*\] (RUN|COPY)", line
            ):
                log(f"  {line.strip()[:110]}")
        proc.wait()
    seconds = time.monotonic() - t0
    if proc.returncode != 0:
        raise SystemExit(f"the build failed (artifacts/container/build.log):\n{''.join(tail)}")
    return seconds


def image_size_mb(engine: Engine, image: str) -> float:
    out = engine("image", "inspect", "--format", "{{.Size}}", image, capture=True)
    return int(out.stdout.strip()) / 1e6


def check_image(engine: Engine, image: str) -> None:
    """What must hold in the image whatever runs it (each a command run in a container)."""
    probes = {
        "SLAM kernels built ahead of time and fresh": [
            "python",
            "-m",
            "server.slam.aot",
            "--check",
        ],
        "runs as a user that is not root": ["sh", "-c", 'test "$(id -u)" != 0'],
        "lcm imports (its libraries are there)": ["python", "-c", "import lcm, gtsam, numba"],
        "numba's cache filled: the JIT kernels load, none compiles": [
            "sh",
            "-c",
            'out=$(NUMBA_DEBUG_CACHE=1 python docker/warm_numba.py 2>&1); echo "$out";'
            " echo \"$out\" | grep -q 'data loaded' && ! echo \"$out\" | grep -q 'data saved'",
        ],
        "the dashboard and the worlds are where the server finds them": [
            "python",
            "-c",
            "from server.core.config import Settings; from bot.world import load_world as w;"
            " assert (Settings().web_dir / 'index.html').is_file(); w('maze')",
        ],
    }
    for what, cmd in probes.items():
        out = engine("run", "--rm", "--network", "host", image, *cmd, check=False, capture=True)
        if out.returncode != 0:
            raise SystemExit(f"image check failed: {what}:\n{out.stdout}{out.stderr}")
        log(f"image: {what}")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass(frozen=True)
class Stack:
    """A running compose project: its name, variables and the server's base URL."""

    engine: Engine
    project: str
    env: dict[str, str]

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.env['BOTLAB_PORT']}"

    def compose(self, *args: str, capture: bool = False) -> subprocess.CompletedProcess[str]:
        return self.engine.compose_run(self.project, self.env, *args, capture=capture)

    def containers(self) -> list[str]:
        """Names of the project's containers, running or not."""
        label = f"com.docker.compose.project={self.project}"
        if self.engine.name == "podman":
            label = f"io.podman.compose.project={self.project}"
        out = self.engine(
            "ps", "-a", "--filter", f"label={label}", "--format", "{{.Names}}", capture=True
        )
        return out.stdout.split()

    def container(self, service: str) -> str:
        for name in self.containers():
            if re.search(rf"[_-]{service}[_-]1$", name):
                return name
        raise LookupError(f"no container of {service} in {self.containers()}")


@contextlib.contextmanager
def stack_up(engine: Engine, image: str, project: str) -> Iterator[Stack]:
    """Both services on free ports and a private LCM bus; everything removed on the way out."""
    env = {
        "BOTLAB_IMAGE": image,
        "BOTLAB_PORT": str(free_port()),
        "BOTLAB_VISER_PORT": str(free_port()),
        "BOTLAB_LCM_URL": f"udpm://239.255.76.67:{20000 + free_port() % 40000}?ttl=0",
        "BOTLAB_WORLD": "maze",
    }
    stack = Stack(engine, project, env)
    try:
        out = stack.compose("up", "-d", capture=True)
        (WORK / "compose-up.log").write_text(out.stdout + out.stderr)
        yield stack
    finally:
        with contextlib.suppress(subprocess.CalledProcessError):
            logs = stack.compose("logs", capture=True)
            (WORK / f"{project}.log").write_text(logs.stdout + logs.stderr)
        stack.compose("down", "-v", "-t", "15", capture=True)
        left = stack.containers()
        if left:
            raise SystemExit(f"containers left after down: {left}")


def get_json(url: str, token: str | None = None, body: object = None) -> Any:
    data = None if body is None else json.dumps(body).encode()
    request = urllib.request.Request(url, data=data, method="GET" if data is None else "POST")
    request.add_header("content-type", "application/json")
    if token:
        request.add_header("Authorization", f"Bearer {token}")
    with urllib.request.urlopen(request, timeout=5) as response:
        return json.loads(response.read())


def wait_for(what: str, probe: Callable[[], T | None], timeout_s: float, every_s: float = 1.0) -> T:
    """Call `probe()` until it returns something true (exceptions count as not yet)."""
    deadline = time.monotonic() + timeout_s
    last: object = None
    while time.monotonic() < deadline:
        try:
            last = result = probe()
        except (OSError, ValueError, LookupError) as exc:
            last = exc
        else:
            if result:
                return result
        time.sleep(every_s)
    raise SystemExit(f"timed out after {timeout_s:.0f} s waiting for {what} (last: {last!r})")


def token_from_logs(stack: Stack) -> str | None:
    out = stack.compose("logs", "server", capture=True)
    match = re.search(r"dashboard: (http://\S+\?token=([\w-]+))", out.stdout + out.stderr)
    if match:
        log(f"compose logs server: dashboard {match.group(1)}")
        return match.group(2)
    return None


def drive_to_goal(stack: Stack, token: str, goal: tuple[float, float], timeout_s: float) -> float:
    """POST the goal; wait until its mission succeeded (guidance reported REACHED for it) with
    SLAM's pose of the robot at the goal; returns the seconds it took."""
    t0 = time.monotonic()
    get_json(f"{stack.url}/api/goal", token, {"x": goal[0], "y": goal[1]})

    def finished() -> dict[str, Any] | None:
        missions = get_json(f"{stack.url}/api/missions")
        mission = max(missions, key=lambda m: m["created_s"])
        if mission["state"] in ("failed", "interrupted"):
            raise SystemExit(f"the goal's mission {mission['state']}: {mission['message']}")
        return mission if mission["state"] == "succeeded" else None

    mission = wait_for(f"the robot at {goal}", finished, timeout_s)
    seconds = time.monotonic() - t0
    state = get_json(f"{stack.url}/api/state")
    pose, truth = state["pose"], state["poses"].get("truth")
    distance = math.hypot(pose["x"] - goal[0], pose["y"] - goal[1])
    where = f"; ground truth {truth['x']:.3f}, {truth['y']:.3f}" if truth else ""
    log(f"mission {mission['id']} succeeded: SLAM pose {pose['x']:.3f}, {pose['y']:.3f}{where}")
    if distance > GOAL_TOLERANCE_M:
        raise SystemExit(f"the robot is {distance:.2f} m from the goal (limit {GOAL_TOLERANCE_M})")
    return seconds


def check_health(stack: Stack) -> None:
    """The health check compose.yaml declares, as the engine runs it, says healthy."""
    name = stack.container("server")
    if stack.engine.name == "podman":  # podman's timers need systemd: run the check once
        out = stack.engine("healthcheck", "run", name, check=False, capture=True)
        if out.returncode != 0:
            raise SystemExit(f"podman healthcheck run {name}: {out.stdout}{out.stderr}")
        log(f"podman healthcheck run {name}: {out.stdout.strip() or 'healthy'}")
        return

    def status() -> str | None:
        out = stack.engine("inspect", "--format", "{{.State.Health.Status}}", name, capture=True)
        return "healthy" if out.stdout.strip() == "healthy" else None

    wait_for(f"{name} healthy", status, 120.0, every_s=2.0)
    log(f"{name}: healthy (docker ran its health check)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default=os.environ.get("BASE") or None, help="base image")
    parser.add_argument("--goal", type=float, nargs=2, default=GOAL_XY, metavar=("X", "Y"))
    parser.add_argument("--timeout-s", type=float, default=300.0, help="for the drive")
    args = parser.parse_args(argv)
    t_start = time.monotonic()
    WORK.mkdir(parents=True, exist_ok=True)
    engine = find_engine()
    log(f"engine: {engine.name} ({' '.join(engine.compose)})")
    base = pick_base(engine, args.base)
    if engine.name == "podman":
        fit_podman(engine, base)
    log(f"base: {base}")
    build_s = build_image(engine, base)
    log(f"built {IMAGE} in {build_s:.0f} s, {image_size_mb(engine, IMAGE):.0f} MB")
    check_image(engine, IMAGE)
    project = f"botlab-check-{os.getpid()}"
    with stack_up(engine, IMAGE, project) as stack:
        log(f"compose up: project {project}, server {stack.url}, bus {stack.env['BOTLAB_LCM_URL']}")
        t0 = time.monotonic()
        wait_for("/api/state", lambda: get_json(f"{stack.url}/api/state"), 180.0)
        log(f"/api/state answers {time.monotonic() - t0:.0f} s after compose up")
        token = wait_for(
            "the dashboard URL in the server's log", lambda: token_from_logs(stack), 30
        )
        wait_for("a SLAM map", lambda: get_json(f"{stack.url}/api/state").get("map"), 120.0)
        # the worker nodes up: guidance reports (the planner, in the same process, is built first)
        wait_for("guidance", lambda: get_json(f"{stack.url}/api/state").get("guidance"), 120.0)
        log(f"map and nodes up {time.monotonic() - t0:.0f} s after compose up")
        goal = (args.goal[0], args.goal[1])
        seconds = drive_to_goal(stack, token, goal, args.timeout_s)
        log(f"goal {goal} reached in {seconds:.0f} s")
        check_health(stack)
    log(f"stopped and removed project {project} (containers, volumes)")
    log(f"passed in {time.monotonic() - t_start:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
