"""A new status channel is one row of the channel table: the server follows it everywhere.

The probe runs in a process of its own: it adds one row to `botlab.channels.CHANNELS` (a
second SLAM's status, on SLAM_BACKUP_STATUS) before the server is imported, edits nothing
else, then publishes on the new channel and reads what the server made of it.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PROBE = r"""
import json, sys, time
from botlab import channels as ch

NEW = ch.Channel("SLAM_BACKUP_STATUS", "slam_status_t", "1 Hz", "backup SLAM →", status="backup")
ch.CHANNELS = (*ch.CHANNELS, NEW)

import typing
sys.path.insert(0, "tests/server")
from server_helpers import anonymous_client
from botlab.bus import Bus
from botlab.codec import channel_codec
from botlab.codes import SlamMode
from botlab.jsonable import field_docs
from botlab.messages import SlamStatus
from server.app import create_app
from server.core.config import Settings
from server.wire import gen_protocol
from server.wire.protocol import StatusFrame

url, data_dir = sys.argv[1], sys.argv[2]
facts = {
    "field_type": str(typing.get_type_hints(StatusFrame)["backup"]),
    "doc": field_docs(StatusFrame)["backup"],
    "js": "@property {SlamStatus|null} backup" in gen_protocol.render_js(),
    "md": "| `backup` | [SlamStatus](#slamstatus) \\| null |" in gen_protocol.render_md(),
}
settings = Settings(
    lcm_url=url, nodes=[], viser_enabled=False, token="status-channel-probe", data_dir=data_dir
)
publisher = Bus(url)
with anonymous_client(create_app(settings)) as client:  # reads need no token
    sent = SlamStatus(SlamMode.LOCALIZATION_ONLY, "/maps/office.yaml", 12.5)
    deadline = time.monotonic() + 20
    while client.get("/api/state").json().get("backup") is None:
        assert time.monotonic() < deadline, "the server never showed SLAM_BACKUP_STATUS"
        publisher.send(NEW.name, channel_codec(NEW.name), sent)
        time.sleep(0.05)
    body = client.get("/api/state").json()
    facts["rest"], facts["rest_slam"] = body["backup"], body["slam"]
    facts["rates"] = NEW.name in body["rates"]
    with client.websocket_connect("/ws") as ws:  # a new client: the latest in its snapshot
        frame = ws.receive_json()
        while frame["type"] != "status":
            frame = ws.receive_json()
        facts["snapshot"] = frame["backup"]
publisher.close()
print(json.dumps(facts))
"""


def test_a_new_status_channel_needs_only_its_row_in_the_channel_table(
    lcm_url: str, tmp_path: Path
) -> None:
    out = subprocess.run(
        [sys.executable, "-c", PROBE, lcm_url, str(tmp_path / "data")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    facts = json.loads(out.stdout.strip().splitlines()[-1])
    # the protocol: a typed, documented field of the status frame, in the docs and the JS types
    assert "SlamStatus" in facts["field_type"] and "None" in facts["field_type"]
    assert facts["doc"].startswith("The last SLAM_BACKUP_STATUS (backup SLAM →, 1 Hz)")
    assert facts["js"] and facts["md"]
    # the intake subscribed it with its type's codec and put it on the status board
    reported = {"mode": "localization_only", "map_path": "/maps/office.yaml", "t": 12.5}
    assert facts["rest"] == reported and facts["rest_slam"] is None
    assert facts["rates"]
    # and a client that connects now gets the latest in its snapshot
    assert facts["snapshot"] == reported
