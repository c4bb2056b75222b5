"""The per-client outbox, without a socket: latest wins per key, queued frames kept."""

from __future__ import annotations

from server.feed.outbox import MapUpdate, Outbox
from server.wire.protocol import Rect


def drain(outbox: Outbox) -> list[object]:
    out = []
    while (frame := outbox.pop()) is not None:
        out.append(frame)
    return out


def test_latest_wins_per_key_keeps_position_and_counts_the_replaced() -> None:
    box = Outbox()
    box.put("hello")
    box.put("pose1", "pose:slam")
    box.put("scan1", "scan")
    box.put("pose2", "pose:slam")
    box.put("pose-odo", "pose:odometry")
    box.put("scan2", "scan")
    assert drain(box) == ["hello", "pose2", "scan2", "pose-odo"]
    assert box.dropped == 2
    assert box.sent == 4


def test_keyless_frames_are_all_kept_in_order() -> None:
    box = Outbox()
    for i in range(5):
        box.put(f"wheels{i}")
    assert drain(box) == [f"wheels{i}" for i in range(5)]
    assert box.dropped == 0


def test_a_full_outbox_drops_its_oldest_queued_frame_first() -> None:
    box = Outbox(max_frames=3)
    box.put("latest", "scan")
    for i in range(4):
        box.put(f"q{i}")
    assert drain(box) == ["latest", "q2", "q3"]
    assert box.dropped == 2


def test_map_updates_merge_into_one_rectangle() -> None:
    box = Outbox()
    box.put(MapUpdate("map", False, Rect(2, 3, 4, 1)), "map")
    box.put(MapUpdate("map", False, Rect(10, 0, 1, 1)), "map")
    (merged,) = drain(box)
    assert merged == MapUpdate("map", False, Rect(2, 0, 9, 4))


def test_a_full_map_update_swallows_rectangles_either_way() -> None:
    box = Outbox()
    box.put(MapUpdate("map", True), "map")
    box.put(MapUpdate("map", False, Rect(0, 0, 1, 1)), "map")
    assert drain(box) == [MapUpdate("map", True)]
    box.put(MapUpdate("map", False, Rect(0, 0, 1, 1)), "map")
    box.put(MapUpdate("map", True), "map")
    assert drain(box) == [MapUpdate("map", True)]


def test_notify_once_until_the_consumer_finds_it_empty() -> None:
    calls: list[int] = []
    box = Outbox(notify=lambda: calls.append(1))
    box.put("a")
    box.put("b")
    assert len(calls) == 1
    assert drain(box) == ["a", "b"]  # the last pop finds it empty and re-arms
    box.put("c")
    assert len(calls) == 2


def test_a_closed_outbox_takes_nothing() -> None:
    box = Outbox()
    box.put("a")
    box.close()
    box.put("b")
    assert drain(box) == []
