"""Shared fixtures: an LCM bus of the test's own (own port, ttl=0), artifacts folder."""

from __future__ import annotations

import contextlib
import os
import random
from collections.abc import Iterator
from pathlib import Path

import pytest

ARTIFACTS = Path(__file__).resolve().parents[1] / "artifacts"


def free_lcm_url() -> str:
    """A multicast URL on a port no other test uses; ttl=0 keeps it on this machine."""
    port = random.Random(os.getpid() * 7919 + random.randrange(1 << 30)).randrange(20000, 60000)
    return f"udpm://239.255.76.67:{port}?ttl=0"


@pytest.fixture
def lcm_url() -> str:
    return free_lcm_url()


@pytest.fixture(scope="module")
def module_lcm_url() -> str:
    """An LCM URL of the module's own, for module-scoped fixtures."""
    return free_lcm_url()


@pytest.fixture
def lcm_bus(lcm_url: str) -> Iterator[object]:
    from botlab.bus import Bus

    bus = Bus(lcm_url)
    yield bus
    bus.close()


@pytest.fixture(autouse=True, scope="module")
def close_the_modules_buses() -> Iterator[None]:
    """Every bus a test module opened is closed when the module ends. LCM holds a bus's
    handlers from C, so a bus left open keeps its sockets for the rest of the session, and a
    process past 1024 descriptors crashes inside LCM's select() (the fuzz, late in the suite)."""
    from botlab.bus import Bus

    opened: list[Bus] = []
    original = Bus.__init__

    def tracking_init(self: Bus, *args: object, **kwargs: object) -> None:
        original(self, *args, **kwargs)  # type: ignore[arg-type]
        opened.append(self)

    Bus.__init__ = tracking_init  # type: ignore[method-assign]
    try:
        yield
    finally:
        Bus.__init__ = original  # type: ignore[method-assign]
        for bus in opened:
            with contextlib.suppress(Exception):
                bus.close()


@pytest.fixture
def artifacts_dir() -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS
