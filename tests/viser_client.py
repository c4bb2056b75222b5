"""A minimal viser client for tests: viser's wire protocol is msgpack over a websocket
(subprotocol `viser-v<version>`), server -> client frames zstd-compressed."""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import AsyncIterator
from typing import Any

import msgspec
import viser
import websockets
import zstandard

VISER_CAMERA = {
    # viser counts a client as connected, and dispatches its clicks, after its first camera
    "type": "ViewerCameraMessage",
    "wxyz": [1.0, 0.0, 0.0, 0.0],
    "position": [0.0, 0.0, 5.0],
    "fov": 1.0,
    "near": 0.01,
    "far": 100.0,
    "image_height": 600,
    "image_width": 800,
    "look_at": [0.0, 0.0, 0.0],
    "up_direction": [0.0, 0.0, 1.0],
}


def viser_messages(raw: bytes) -> list[dict[str, Any]]:
    """Decode one server -> client frame: [u64 size][u64 zsize][zstd msgpack][binary buffers]."""
    size = int.from_bytes(raw[0:8], "little")
    zsize = int.from_bytes(raw[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(raw[16 : 16 + zsize], max_output_size=size)
    messages: list[dict[str, Any]] = msgspec.msgpack.decode(inner)["messages"]
    return messages


@contextlib.asynccontextmanager
async def viser_client(url: str, **connect: Any) -> AsyncIterator[Any]:
    """A websocket joined to the viser server at `url` (http://...), its first camera sent.

    `connect`: more options of `websockets.connect` (`origin`, `additional_headers`)."""
    ws_url = url.replace("http://", "ws://")
    protocols = [f"viser-v{viser.__version__}"]
    async with websockets.connect(ws_url, subprotocols=protocols, **connect) as ws:
        await ws.send(msgspec.msgpack.encode(VISER_CAMERA))
        yield ws


def floor_click_message(
    ray_origin: tuple[float, float, float], ray_direction: tuple[float, float, float]
) -> dict[str, Any]:
    """The ScenePointerMessage of a click along a ray (viser's floor-click event)."""
    return {
        "type": "ScenePointerMessage",
        "event_type": "click",
        "ray_origin": list(ray_origin),
        "ray_direction": list(ray_direction),
        "screen_pos": [[0.5, 0.5]],
        "modifier": None,
    }


async def viser_floor_click(
    url: str,
    x: float,
    y: float,
    *,
    wait_for_node: str = "/map",
    timeout_s: float = 10.0,
    **connect: Any,
) -> list[str]:
    """Join a viser server as a client, wait for a scene node, click the floor at (x, y).

    Returns:
        `"Type:name"` of every scene message seen.
    """
    seen: list[str] = []
    async with viser_client(url, **connect) as ws:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                raw = await asyncio.wait_for(ws.recv(), timeout=0.2)
            except TimeoutError:
                continue
            if isinstance(raw, bytes):
                seen += [f"{m['type']}:{m.get('name', '')}" for m in viser_messages(raw)]
            if any(s.endswith(":" + wait_for_node) for s in seen):
                break
        else:
            raise AssertionError(f"no {wait_for_node} in the 3D scene: {sorted(set(seen))}")
        await asyncio.sleep(0.3)  # let viser register the client's camera first
        # from above, slanted
        click = floor_click_message((x - 1.0, y - 1.0, 2.0), (0.5, 0.5, -1.0))
        await ws.send(msgspec.msgpack.encode(click))
        await asyncio.sleep(0.5)
    return seen
