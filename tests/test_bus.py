"""The LCM adapter: typed delivery over real LCM, malformed bytes dropped and counted."""

from __future__ import annotations

import gc
import os
from pathlib import Path

import pytest

from botlab.bus import Bus
from botlab.channels import CHANNELS, channel_table_markdown
from lcmtypes import pose2D_t, twist2D_t


def test_typed_delivery_and_bad_packets_counted(lcm_url: str) -> None:
    rx, tx = Bus(lcm_url), Bus(lcm_url)
    got: list[pose2D_t] = []
    rx.subscribe("POSE", pose2D_t, got.append)
    good = pose2D_t()
    good.x = 1.5
    tx.publish("POSE", good)
    tx.publish_bytes("POSE", b"\x00\x01garbage")
    tx.publish("POSE", twist2D_t())  # wrong fingerprint
    tx.publish("POSE", good)
    for _ in range(50):
        rx.handle(0.05)
        if rx.stats["POSE"].received >= 4:
            break
    assert [m.x for m in got] == [1.5, 1.5]
    assert rx.stats["POSE"].decode_errors == 2


def test_handler_errors_do_not_stop_delivery(lcm_url: str) -> None:
    rx, tx = Bus(lcm_url), Bus(lcm_url)
    seen: list[float] = []

    def picky(msg: pose2D_t) -> None:
        if msg.x < 0:
            raise ValueError("negative")
        seen.append(msg.x)

    rx.subscribe("P", pose2D_t, picky)
    for x in (-1.0, 2.0):
        m = pose2D_t()
        m.x = x
        tx.publish("P", m)
    for _ in range(50):
        rx.handle(0.05)
        if rx.stats["P"].received >= 2:
            break
    assert seen == [2.0]
    assert rx.stats["P"].handler_errors == 1


def test_readme_channel_table_is_true() -> None:
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    assert channel_table_markdown() in readme
    assert len({c.name for c in CHANNELS}) == len(CHANNELS)


def test_udpm_urls_get_a_large_receive_buffer() -> None:
    from botlab.bus import RECV_BUF_BYTES, with_receive_buffer

    assert with_receive_buffer("udpm://239.255.76.67:7667?ttl=0") == (
        f"udpm://239.255.76.67:7667?ttl=0&recv_buf_size={RECV_BUF_BYTES}"
    )
    assert with_receive_buffer("udpm://239.255.76.67:7667") == (
        f"udpm://239.255.76.67:7667?recv_buf_size={RECV_BUF_BYTES}"
    )
    kept = "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=1000"
    assert with_receive_buffer(kept) == kept
    assert with_receive_buffer("memq://") == "memq://"


def test_a_closed_bus_still_referenced_holds_no_descriptors(lcm_url: str) -> None:
    """A traceback logged from a handler keeps its Bus alive; the LCM handle must not be."""

    def open_descriptors() -> int:
        return len(os.listdir("/proc/self/fd"))

    kept: list[Bus] = []
    gc.collect()
    before = open_descriptors()
    for _ in range(20):
        bus = Bus(lcm_url)
        bus.subscribe("MBOT_VEL_CMD", twist2D_t, lambda _m: None)
        bus.publish("MBOT_VEL_CMD", twist2D_t())
        bus.handle(0.05)
        bus.close()
        kept.append(bus)
    gc.collect()
    assert open_descriptors() <= before + 1
    kept[0].publish("MBOT_VEL_CMD", twist2D_t())  # dropped: nothing to send it with
    assert kept[0].handle(0.0) is False
    with pytest.raises(RuntimeError, match="closed"):
        kept[0].subscribe("MBOT_VEL_CMD", twist2D_t, lambda _m: None)
