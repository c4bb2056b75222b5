"""The LCM adapter: typed delivery over real LCM, malformed bytes dropped and counted."""

from __future__ import annotations

import gc
import os
from pathlib import Path

import pytest

from botlab import codec
from botlab.bus import Bus, SharedLcm
from botlab.channels import CHANNELS, SLAM_POSE, channel_table_markdown
from botlab.types import Pose2D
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


class CountingPoseCodec:
    """`codec.POSE` that counts its decodes."""

    def __init__(self) -> None:
        self.decodes = 0

    @property
    def type_name(self) -> str:
        return codec.POSE.type_name

    def decode(self, data: bytes) -> Pose2D:
        self.decodes += 1
        return codec.POSE.decode(data)


def test_handlers_of_one_channel_share_one_decode(lcm_url: str) -> None:
    rx, tx = Bus(lcm_url), Bus(lcm_url)
    counting = CountingPoseCodec()
    first: list[Pose2D] = []
    second: list[Pose2D] = []

    def failing(_pose: Pose2D) -> None:
        raise RuntimeError("this handler always fails")

    rx.subscribe(SLAM_POSE, counting, first.append)
    rx.subscribe(SLAM_POSE, counting, failing)
    rx.subscribe(SLAM_POSE, counting, second.append)
    tx.send(SLAM_POSE, codec.POSE, Pose2D(1.0, 2.0, 0.5, 3.0))
    tx.publish_bytes(SLAM_POSE, b"\x00\x01garbage")
    tx.send(SLAM_POSE, codec.POSE, Pose2D(-1.0, 0.0, 0.0, 4.0))
    for _ in range(50):
        rx.handle(0.05)
        if rx.stats[SLAM_POSE].received >= 3:
            break
    stats = rx.stats[SLAM_POSE]
    assert [p.x for p in first] == [1.0, -1.0]
    assert all(a is b for a, b in zip(first, second, strict=True))
    assert counting.decodes == 3 and stats.received == 3
    assert stats.decode_errors == 1 and stats.handler_errors == 2
    rx.close()
    tx.close()


def _drain(bus: Bus, channel: str, count: int) -> None:
    for _ in range(100):
        bus.handle(0.05)
        if channel in bus.stats and bus.stats[channel].received >= count:
            return


def test_buses_sharing_one_handle_each_get_their_channels_on_their_own_queue(
    lcm_url: str,
) -> None:
    shared = SharedLcm(lcm_url)
    busy, free, tx = Bus(lcm_url, shared=shared), Bus(lcm_url, shared=shared), Bus(lcm_url)
    busy_poses: list[Pose2D] = []
    free_poses: list[Pose2D] = []
    free_raw: list[str] = []
    busy.subscribe(SLAM_POSE, codec.POSE, busy_poses.append)
    free.subscribe(SLAM_POSE, codec.POSE, free_poses.append, queue_capacity=100)
    free.subscribe_raw("PING", lambda channel, _data: free_raw.append(channel))
    shared.start()
    try:
        for k in range(40):  # more than the busy bus's queue holds (30, LCM's default)
            tx.send(SLAM_POSE, codec.POSE, Pose2D(float(k), 0.0, 0.0, float(k)))
        busy.publish_bytes("PING", b"from a bus of the shared handle")
        _drain(free, SLAM_POSE, 40)
        for _ in range(40):
            free.handle(0.05)
            if free_raw:
                break
        # The busy bus's node never looked at its queue meanwhile: the free one got everything.
        assert [p.x for p in free_poses] == [float(k) for k in range(40)]
        assert free_raw == ["PING"] and busy_poses == []
        while busy.handle(0.0):
            pass
        assert [p.x for p in busy_poses] == [float(k) for k in range(30)]
        assert busy.stats[SLAM_POSE].received == 30 and free.stats[SLAM_POSE].received == 40
        assert "PING" not in busy.stats
        busy.close()  # its node is gone: the other bus still gets the channel
        tx.send(SLAM_POSE, codec.POSE, Pose2D(99.0, 0.0, 0.0, 99.0))
        _drain(free, SLAM_POSE, 41)
        assert free_poses[-1].x == 99.0 and len(busy_poses) == 30
    finally:
        shared.stop()
        for bus in (busy, free, tx):
            bus.close()


def test_a_bus_shares_only_a_handle_on_its_own_url(lcm_url: str) -> None:
    shared = SharedLcm(lcm_url)
    with pytest.raises(ValueError, match="cannot share"):
        Bus("udpm://239.255.76.67:7999?ttl=0", shared=shared)
