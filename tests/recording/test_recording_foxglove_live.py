"""The live Foxglove endpoint, spoken to with Foxglove's WebSocket protocol by a small client."""

from __future__ import annotations

import base64
import json
import struct
import time
from typing import Any

import pytest
from mcap.records import Schema
from mcap_protobuf.decoder import DecoderFactory
from websockets.sync.client import connect

from bot.node import SimNodeConfig, start_sim_thread
from botlab.bus import Bus
from botlab.recording.foxglove_live import FoxgloveLive, FoxgloveLiveConfig

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
"""Foxglove's protocol names, newest first (foxglove-sdk 0.30 accepts only the first)."""
MESSAGE_DATA = 0x01
SPEED = 2.0
WINDOW_S = 2.0


def advertised(ws: Any, topics: set[str], timeout_s: float = 15.0) -> dict[str, dict[str, Any]]:
    """Read server messages until every topic in `topics` has been advertised."""
    channels: dict[str, dict[str, Any]] = {}
    deadline = time.monotonic() + timeout_s
    while not topics <= channels.keys():
        frame = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
        if isinstance(frame, str):
            message = json.loads(frame)
            if message["op"] == "advertise":
                channels.update({c["topic"]: c for c in message["channels"]})
    return channels


def subscribe(ws: Any, channel_id: int, timeout_s: float = 10.0) -> set[int]:
    """Subscribe until the server takes it; returns the subscription ids sent.

    foxglove-sdk 0.30 may advertise a channel a moment before it accepts subscriptions to it:
    it then answers with a status "Unknown channel ID", and the client asks again.
    """
    ids: set[int] = set()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        ids.add(len(ids) + 1)
        request = {"id": max(ids), "channelId": channel_id}
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [request]}))
        while True:
            frame = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
            if isinstance(frame, bytes) and frame[0] == MESSAGE_DATA:
                return ids
            if isinstance(frame, str) and "Unknown channel" in json.loads(frame).get("message", ""):
                break
    raise AssertionError("the server never took the subscription")


def test_a_foxglove_client_gets_laser_scans_at_the_lidar_rate(lcm_url: str) -> None:
    live = FoxgloveLive(lcm_url, FoxgloveLiveConfig(port=0))
    live.start()
    node, thread, stop = start_sim_thread(SimNodeConfig(lcm_url=lcm_url, speed=SPEED))
    tap = Bus(lcm_url)
    lidar_on_bus: list[float] = []
    tap.subscribe_raw("LIDAR", lambda _c, _d: lidar_on_bus.append(time.monotonic()))
    try:
        with connect(live.url, subprotocols=SUBPROTOCOLS, open_timeout=10) as ws:
            assert ws.subprotocol in SUBPROTOCOLS
            channels = advertised(ws, {"/LIDAR", "/MBOT_ODOMETRY", "/tf", "/lcm/LIDAR"})
            scan_channel = channels["/LIDAR"]
            assert scan_channel["schemaName"] == "foxglove.LaserScan"
            assert scan_channel["encoding"] == "protobuf"
            subscriptions = subscribe(ws, scan_channel["id"])
            tap.start()
            scans: list[tuple[int, bytes]] = []
            started = time.monotonic()
            while time.monotonic() - started < WINDOW_S:
                frame = ws.recv(timeout=2.0)
                if isinstance(frame, bytes) and frame[0] == MESSAGE_DATA:
                    subscription, log_time_ns = struct.unpack_from("<IQ", frame, 1)
                    assert subscription in subscriptions
                    scans.append((log_time_ns, frame[13:]))
            ended = time.monotonic()
            tap.stop()
    finally:
        stop.set()
        thread.join(timeout=5)
        live.stop()
    on_bus = [t for t in lidar_on_bus if started + 0.2 <= t <= ended - 0.2]
    assert len(on_bus) >= 0.8 * 8.0 * SPEED * (WINDOW_S - 0.4)  # the sim's 8 Hz, sped up
    assert len(scans) >= len(on_bus)  # none lost or thinned out
    assert len(scans) <= len(lidar_on_bus) + 1
    schema = Schema(
        id=1,
        name=scan_channel["schemaName"],
        encoding=scan_channel["schemaEncoding"],
        data=base64.b64decode(scan_channel["schema"]),
    )
    decode = DecoderFactory().decoder_for("protobuf", schema)
    assert decode is not None
    scan = decode(scans[-1][1])
    assert scan.frame_id == "laser" and len(scan.ranges) > 300
    assert 0 < scan.start_angle < scan.end_angle <= 6.3
    assert sum(1 for r in scan.ranges if 0.05 < r < 12.0) > 100
    assert node.published > 0


def test_the_endpoint_is_loopback_and_read_only(lcm_url: str) -> None:
    live = FoxgloveLive(lcm_url, FoxgloveLiveConfig(port=0))
    live.start()
    try:
        with connect(live.url, subprotocols=SUBPROTOCOLS, open_timeout=10) as ws:
            info = json.loads(ws.recv(timeout=5))
        assert info["op"] == "serverInfo"
        assert "clientPublish" not in info.get("capabilities", [])
        assert live.url.startswith("ws://127.0.0.1:")
    finally:
        live.stop()
    with pytest.raises(RuntimeError):
        live.port  # noqa: B018
