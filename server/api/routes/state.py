"""`GET /api/state`: poses, velocity, goal, mission, nodes, channel rates and drop counts."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from server.api.deps import RuntimeDep
from server.frames import POSE_SOURCES, finite

router = APIRouter(prefix="/state", tags=["state"])


@router.get("")
def get_state(runtime: RuntimeDep) -> dict[str, Any]:
    """Everything the status bar shows, in one JSON object."""
    state, bridge = runtime.state, runtime.bridge
    rates, dropped = bridge.rates()
    best = state.best_pose()
    with state.lock:
        poses = {
            s: {"x": p.x, "y": p.y, "theta": p.theta, "t": p.t}
            for s in POSE_SOURCES
            if (p := state.poses.get(s)) is not None
        }
        velocity = state.velocity
        goal = state.goal
        layer = state.map
        body: dict[str, Any] = {
            "pose": None if best is None else {"source": best[0], **poses[best[0]]},
            "poses": poses,
            "velocity": None
            if velocity is None
            else {"vx": velocity.vx, "wz": velocity.wz, "t": velocity.t},
            "goal": None if goal is None else {"x": goal.x, "y": goal.y, "theta": goal.theta},
            "path_length": len(state.path),
            "map": None
            if layer is None
            else {
                "width": int(layer.cells.shape[1]),
                "height": int(layer.cells.shape[0]),
                "cell_size_m": layer.cell_size_m,
                "version": layer.version,
            },
            "motion": state.motion,
            "scan": None if state.scan is None else {"t": state.scan.t, "beams": len(state.scan)},
        }
    body.update(bridge.status_body())
    body["nodes"] = runtime.supervisor.public()
    body["rates"] = rates
    body["dropped"] = dropped
    body["dropped_total"] = sum(dropped.values())
    body["ws"] = {
        "clients": len(runtime.hub.clients),
        "dropped": runtime.hub.ws_dropped_total(),
        "per_client": runtime.hub.client_stats(),
    }
    body["lcm_url"] = runtime.settings.lcm_url
    viz = runtime.viz3d
    body["viz3d_url"] = getattr(viz, "url", None) if viz is not None else None
    cleaned: dict[str, Any] = finite(body)
    return cleaned
