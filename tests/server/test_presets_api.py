"""The seed's presets beside the defaults: what each changes, and a node switched to one (it
restarts with `--preset NAME`)."""

from __future__ import annotations

import sys
from pathlib import Path

from server_helpers import TEST_TOKEN, authorized_client, wait_for

from server.app import create_app
from server.core.config import NodeSpec, Settings
from server.supervision.presets import current_preset, node_presets, preset_tables, with_preset


def test_the_seed_presets_name_what_they_change() -> None:
    tables = preset_tables()
    planner = node_presets("planner", ["botlab", "node", "planner"], tables["planner"])
    assert planner.current == "default"
    seed = {p.name: p.changes for p in planner.presets}["seed"]
    assert seed["step_costs"] == "uniform" and seed["heuristic"] == "chebyshev"
    assert {p.name: p.changes for p in planner.presets}["default"] == {}
    guidance = {p.name: p.changes for p in node_presets("guidance", [], tables["guidance"]).presets}
    assert guidance["seed"]["lookahead_max_m"] == 0.05  # the seed's 5 cm
    slam = {p.name: p.changes for p in node_presets("slam", [], tables["slam"]).presets}
    assert slam["seed"]["map_size_pixels"] == 800 and slam["seed"]["deskew"] is False


def test_with_preset_replaces_the_selected_one() -> None:
    argv = ["botlab", "node", "slam", "--preset", "seed", "--param", "a=1"]
    assert current_preset(argv) == "seed"
    switched = with_preset(argv, "default")
    assert current_preset(switched) == "default"
    assert switched == ["botlab", "node", "slam", "--param", "a=1", "--preset", "default"]
    assert current_preset(with_preset(["x", "--preset=seed"], "default")) == "default"


def test_a_preset_goes_to_its_nodes_part_of_a_joined_process() -> None:
    argv = ["py", "-m", "botlab.cli", "node", "planner", "--lcm-url", "u", "+", "guidance"]
    argv += ["--lcm-url", "u", "--preset", "seed", "+", "explorer", "--lcm-url", "u"]
    guidance = with_preset(argv, "default", "guidance")
    assert guidance[7:13] == ["+", "guidance", "--lcm-url", "u", "--preset", "default"]
    assert guidance[13:] == ["+", "explorer", "--lcm-url", "u"]
    planner = with_preset(argv, "seed", "planner")
    assert planner[4:9] == ["planner", "--lcm-url", "u", "--preset", "seed"]
    assert planner[9:] == argv[7:]
    tables = preset_tables()
    shown = node_presets("guidance", argv, tables["guidance"], "planner+guidance+explorer")
    assert (shown.current, shown.process) == ("seed", "planner+guidance+explorer")
    assert node_presets("planner", argv, tables["planner"]).current == "default"


def test_a_node_switched_to_the_seed_preset_restarts_with_it(lcm_url: str, tmp_path: Path) -> None:
    """The default layout: planner and guidance in one supervised process."""
    sleeper = [sys.executable, "-c", "import time; time.sleep(60)", "node", "planner"]
    sleeper += ["--lcm-url", lcm_url, "+", "guidance", "--lcm-url", lcm_url]
    settings = Settings(
        lcm_url=lcm_url,
        nodes=[NodeSpec(name="planner+guidance", command=sleeper)],
        viser_enabled=False,
        token=TEST_TOKEN,
        data_dir=tmp_path / "data",
    )
    process = "/api/nodes/planner+guidance"
    with authorized_client(create_app(settings)) as client:
        listed = client.get("/api/presets").json()
        assert [(n["node"], n["process"], n["current"]) for n in listed] == [
            ("planner", "planner+guidance", "default"),
            ("guidance", "planner+guidance", "default"),
        ]
        pid = wait_for(lambda: client.get(process).json()["pid"])
        answer = client.post("/api/presets", json={"node": "guidance", "preset": "seed"})
        assert answer.status_code == 200
        assert [n["current"] for n in answer.json()] == ["default", "seed"]
        node = wait_for(lambda: (n := client.get(process).json())["pid"] and n)
        assert node["pid"] != pid and node["argv"][-2:] == ["--preset", "seed"]
        assert node["argv"][:8] == sleeper[:8]  # the planner's part is as it was
        unknown = client.post("/api/presets", json={"node": "planner", "preset": "nope"})
        assert unknown.status_code == 404
        absent = client.post("/api/presets", json={"node": "slam", "preset": "seed"})
        assert absent.status_code == 404
        client.app.state.runtime.gate.close("a replay is shown")  # type: ignore[attr-defined]
        refused = client.post("/api/presets", json={"node": "planner", "preset": "seed"})
        assert refused.status_code == 409
