"""Server fixtures: settings on the test's own LCM URL, a lifespan TestClient, LCM recorders."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from server_helpers import TEST_TOKEN, Recorder, authorized_client

from botlab.bus import Bus
from server.app import create_app
from server.core.config import Settings


@pytest.fixture
def settings(lcm_url: str, tmp_path: Path) -> Settings:
    """No nodes, no 3D view, the test's own bus and data directory, a known token."""
    return Settings(
        lcm_url=lcm_url,
        nodes=[],
        viser_enabled=False,
        token=TEST_TOKEN,
        data_dir=tmp_path / "data",
    )


@pytest.fixture
def client(settings: Settings) -> Iterator[TestClient]:
    with authorized_client(create_app(settings)) as test_client:
        yield test_client


@pytest.fixture
def recorder(lcm_url: str) -> Iterator[Recorder]:
    bus = Bus(lcm_url)
    rec = Recorder(bus)
    bus.start()
    yield rec
    bus.stop()


@pytest.fixture
def publisher(lcm_url: str) -> Bus:
    """A bus to play the bot and the nodes."""
    return Bus(lcm_url)
