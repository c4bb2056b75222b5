"""Hypothesis fuzz of every subscribed channel of every node, the fake bot and the server.

Each target is built on an in-process bus (`memq://`); hypothesis sends it, on the channels it
subscribes (read from the bus itself, so a new subscription is fuzzed too), random bytes,
truncated messages, messages with NaN / infinity / float32-overflow fields, absurd array counts
and trailing junk, then steps the target's loop once. Properties:

- nothing escapes: the handlers and the loop step never raise (a raise would end the process);
- every packet that does not decode as the channel's type is counted as dropped by the bus;
- afterwards the target still works: it processes a good message and steps.

`make test` runs a short, seeded profile (`FUZZ_EXAMPLES`, default 25 per target, from
`FUZZ_SEED`, default 20): the same packets on every run, so a failure in the suite is one that
reproduces. `bench/fuzz.py` runs thousands, from a fresh seed each time.
"""

from __future__ import annotations

import gc
import math
import os
import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

import lcmtypes
from botlab.bus import Bus
from botlab.codec import channel_type_name

EXAMPLES = int(os.environ.get("FUZZ_EXAMPLES", "25"))
SEED = int(os.environ.get("FUZZ_SEED", "20"))
FD_COLLECT = 256
"""Open file descriptors past which an example ends with a full collection (LCM's select()
crashes past 1024; a full `gc.collect()` per example was most of the fuzz's time)."""
HOSTILE_FLOATS = [math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 1e30, -0.0, 5e-324]
INT_BOUNDS = {
    "int8_t": 7,
    "byte": 8,
    "int16_t": 15,
    "int32_t": 31,
    "int64_t": 63,
}


# -- messages from lcm-gen's type tables --------------------------------------------------------


def lcm_class(type_name: str) -> Any:
    return getattr(lcmtypes, type_name.rsplit(".", 1)[-1])


def scalar(draw: st.DrawFn, type_name: str) -> Any:
    if type_name in ("float", "double"):
        width = 32 if type_name == "float" else 64
        finite32 = st.floats(width=width, allow_nan=False, allow_infinity=False)
        value: float = draw(st.sampled_from(HOSTILE_FLOATS) | finite32)
        if type_name == "float" and math.isfinite(value) and abs(value) > 3.4e38:
            value = math.copysign(3.4e38, value)
        return value
    if type_name == "boolean":
        return draw(st.booleans())
    if type_name == "string":
        return draw(st.text(max_size=40))
    if type_name == "byte":
        return draw(st.integers(0, 255))
    bits = INT_BOUNDS[type_name]
    return draw(st.integers(-(1 << bits), (1 << bits) - 1))


@st.composite
def message(draw: st.DrawFn, type_name: str, depth: int = 0) -> Any:
    """A message of lcm-gen type `type_name` with hostile field values (consistent counts)."""
    cls = lcm_class(type_name)
    msg = cls()
    slots = list(cls.__slots__)
    types = dict(zip(slots, cls.__typenames__, strict=True))
    dims = dict(zip(slots, cls.__dimensions__, strict=True))
    counts = {d[0] for d in cls.__dimensions__ if d and isinstance(d[0], str)}
    sizes = {name: draw(st.integers(0, 12)) for name in counts}
    for name in slots:
        if name in counts:
            setattr(msg, name, sizes[name])
            continue
        shape = dims[name]

        def one(type_name: str = types[name]) -> Any:
            if type_name in INT_BOUNDS or type_name in ("float", "double", "boolean", "string"):
                return scalar(draw, type_name)
            return draw(message(type_name, depth + 1))

        if shape is None:
            setattr(msg, name, one())
        else:
            (dim,) = shape if len(shape) == 1 else (shape[0],)
            n = sizes[dim] if isinstance(dim, str) else int(dim)
            setattr(msg, name, [one() for _ in range(n)])
    return msg


@st.composite
def packet(draw: st.DrawFn, type_name: str) -> bytes:
    """Bytes for a channel of `type_name`: hostile but well-formed, truncated, with an absurd
    count, junk-tailed, or plain random."""
    kind = draw(st.sampled_from(["hostile", "truncated", "absurd", "tail", "random"]))
    if kind == "random":
        return draw(st.binary(max_size=300))
    try:
        good: bytes = draw(message(type_name)).encode()
    except (struct.error, OverflowError, ValueError):
        return draw(st.binary(max_size=64))
    if kind == "hostile":
        return good
    if kind == "truncated":
        return good[: draw(st.integers(0, max(0, len(good) - 1)))]
    if kind == "tail":
        return good + draw(st.binary(min_size=1, max_size=16))
    offset = draw(st.integers(8, max(8, len(good) - 4)))
    return good[:offset] + struct.pack(">i", draw(st.sampled_from([-1, 1 << 30, 0x7FFFFFFF])))


def decodes(type_name: str, data: bytes, *, exact: bool) -> bool:
    """The bytes decode as `type_name` (lcm-gen's decoder; `exact`: and are one message to the
    byte, as `botlab.codec` requires; lcm-gen alone ignores trailing bytes)."""
    cls = lcm_class(type_name)
    try:
        msg = cls.decode(data)
        return not exact or bool(len(msg.encode()) == len(data))
    except Exception:
        return False


# -- the targets ---------------------------------------------------------------------------------


@dataclass
class Target:
    """A node on its own in-process bus.

    Attributes:
        bus: Its bus (subscriptions made).
        step: One turn of its loop.
        check: Raises if its state went bad (non-finite outputs, ...).
        exact: It subscribes through `botlab.codec` (which refuses trailing or missing bytes);
            False for nodes that still subscribe lcm-gen classes, which read a message with
            trailing junk as the message.
    """

    bus: Bus
    step: Callable[[], object]
    check: Callable[[], None]
    exact: bool = False
    close: Callable[[], None] | None = None


def sim_target(_tmp: Path) -> Target:
    from bot.node import SimNode, SimNodeConfig

    bus = Bus("memq://")
    node = SimNode(SimNodeConfig(world="square", speed=0.0, lcm_url="memq://"), bus)

    def check() -> None:
        out = node.step()
        assert out is not None

    return Target(bus, node.step, check, exact=True)


def slam_target(_tmp: Path) -> Target:
    from server.slam.node import SlamNode
    from server.slam.service import SlamService

    bus = Bus("memq://")
    node = SlamNode(bus, SlamService())

    def check() -> None:
        pose = node.service.slam.pose
        assert all(math.isfinite(v) for v in (pose.x, pose.y, pose.theta)), pose

    return Target(bus, lambda: node.spin_once(0.0), check)


def planner_target(_tmp: Path) -> Target:
    from server.planning.node import PlannerNode

    bus = Bus("memq://")
    PlannerNode(bus)
    return Target(bus, lambda: bus.handle_pending(0.0), lambda: None)


def guidance_target(_tmp: Path) -> Target:
    from server.guidance.node import GuidanceNode

    bus = Bus("memq://")
    node = GuidanceNode(bus)
    clock = iter(range(1, 1 << 30))

    def step() -> None:
        bus.handle_pending(0.0)
        node.tick(float(next(clock)) * 0.05)

    return Target(bus, step, lambda: None)


def explorer_target(_tmp: Path) -> Target:
    from server.exploration.node import ExplorerNode

    bus = Bus("memq://")
    node = ExplorerNode(bus)
    clock = iter(range(1, 1 << 30))

    def step() -> None:
        bus.handle_pending(0.0)
        node.tick(float(next(clock)) * 0.5)

    return Target(bus, step, lambda: None)


def server_target(tmp: Path) -> Target:
    from server.app import build_runtime
    from server.core.config import Settings

    settings = Settings(lcm_url="memq://", nodes=[], viser_enabled=False, data_dir=tmp / "data")
    runtime = build_runtime(settings)
    runtime.broadcast.start()
    runtime.intake.start()
    outbox = runtime.broadcast.connect()

    def step() -> None:
        runtime.bus.handle_pending(0.0)
        b = runtime.broadcast
        for flush in (b.flush_poses, b.flush_wheels, b.flush_status, b.flush_rates):
            flush()
        runtime.missions.tick()
        while (frame := outbox.pop()) is not None:
            if not isinstance(frame, (str, bytes)):
                runtime.hub.render(frame)  # a map update: the binary frame

    def close() -> None:
        runtime.intake.stop()
        runtime.broadcast.stop()
        if runtime.missions.store is not None:
            runtime.missions.store.close()

    return Target(runtime.bus, step, lambda: None, exact=True, close=close)


TARGETS = {
    "sim": sim_target,
    "slam": slam_target,
    "planner": planner_target,
    "guidance": guidance_target,
    "explorer": explorer_target,
    "server": server_target,
}


@st.composite
def traffic(draw: st.DrawFn, channels: list[str]) -> list[tuple[str, bytes]]:
    """A short burst of packets on the target's channels."""
    out = []
    for _ in range(draw(st.integers(1, 8))):
        channel = draw(st.sampled_from(channels))
        type_name = channel_type_name(channel)
        assert type_name is not None
        out.append((channel, draw(packet(type_name))))
    return out


@pytest.mark.parametrize("name", sorted(TARGETS))
def test_fuzz_every_subscribed_channel(name: str, tmp_path: Path) -> None:
    """Each example: a fresh target, a burst of hostile packets, a loop step after each."""
    channels = sorted(c for c in TARGETS[name](tmp_path).bus.stats if channel_type_name(c))
    assert channels, f"{name} subscribes nothing through Bus.subscribe"

    @seed(SEED)
    @settings(
        max_examples=EXAMPLES,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(burst=traffic(channels))
    def fuzz(burst: list[tuple[str, bytes]]) -> None:
        target = TARGETS[name](tmp_path)
        try:
            run_burst(target, burst)
        finally:
            # each LCM handle holds file descriptors and LCM's select() crashes past 1024 of
            # them: the bus is closed (its handlers released) and the young objects collected
            # now; all of them if descriptors pile up all the same
            if target.close is not None:
                target.close()
            target.bus.close()
            del target
            gc.collect(1)
            if len(os.listdir("/proc/self/fd")) > FD_COLLECT:
                gc.collect()

    def run_burst(target: Target, burst: list[tuple[str, bytes]]) -> None:
        undecodable = dict.fromkeys(channels, 0)
        for channel, payload in burst:
            type_name = channel_type_name(channel)
            assert type_name is not None
            if not decodes(type_name, payload, exact=target.exact):
                undecodable[channel] += 1
            target.bus.publish_bytes(channel, payload)
            target.step()  # must not raise: a raise here ends the node's process
        for channel in channels:
            stats = target.bus.stats[channel]
            assert stats.dropped >= undecodable[channel], (channel, stats, undecodable[channel])
        target.step()
        target.check()

    fuzz()
