"""The LCM types: wire-identical to the MBot's, and the committed Python matches lcm-gen."""

from __future__ import annotations

import filecmp
import shutil
import subprocess
from pathlib import Path

import pytest

import lcmtypes

ROOT = Path(__file__).resolve().parents[1]
MBOT_FINGERPRINTS = {
    "pose2D_t": "1f317af1246276ac",
    "lidar_t": "89dc5b879a5056cf",
    "occupancy_grid_t": "d5447e494a66cc92",
    "path2D_t": "efadf583af374079",
    "planner_request_t": "f0e8bae380b1d5fa",
    "mbot_slam_reset_t": "41b599f392e6d5c1",
    "particles_t": "e2a767ec6d2ab420",
    "twist2D_t": "85d72aee83523195",
    "mbot_encoders_t": "aefa0bcd9e362081",
    "mbot_imu_t": "9ef39a5ffc75e462",
    "mbot_motor_vel_t": "8119c7c9136961b1",
    "mbot_motor_pwm_t": "76800874d953b1e9",
    "timestamp_t": "4d0d41c1f105b12f",
}


@pytest.mark.parametrize(("name", "fingerprint"), sorted(MBOT_FINGERPRINTS.items()))
def test_mbot_types_are_wire_identical(name: str, fingerprint: str) -> None:
    msg_type = getattr(lcmtypes, name)
    assert msg_type._get_packed_fingerprint().hex() == fingerprint


def test_committed_python_matches_lcm_gen(tmp_path: Path) -> None:
    lcm_gen = shutil.which("lcm-gen") or str(Path(__import__("sys").executable).parent / "lcm-gen")
    defs = sorted((ROOT / "lcmtypes" / "defs").glob("*.lcm"))
    subprocess.run([lcm_gen, "-p", "--ppath", str(tmp_path), *map(str, defs)], check=True)
    generated = tmp_path / "lcmtypes"
    names = sorted(p.name for p in generated.glob("*.py"))
    committed = sorted(p.name for p in (ROOT / "lcmtypes").glob("*.py") if p.name != "codec.py")
    assert names == committed, "lcmtypes/ has files lcm-gen would not make (or lacks some)"
    _, mismatch, errors = filecmp.cmpfiles(generated, ROOT / "lcmtypes", names, shallow=False)
    assert not mismatch and not errors, f"stale generated code, run `make generate`: {mismatch}"


def test_every_definition_round_trips() -> None:
    for path in sorted((ROOT / "lcmtypes" / "defs").glob("*.lcm")):
        msg_type = getattr(lcmtypes, path.stem)
        msg = msg_type()
        assert msg_type.decode(msg.encode()).encode() == msg.encode()


def test_wrong_fingerprint_is_refused() -> None:
    data = lcmtypes.pose2D_t().encode()
    with pytest.raises(ValueError):
        lcmtypes.twist2D_t.decode(data)
