"""The alert board: occurrences and persisting conditions, clearing, acknowledging, trimming."""

from __future__ import annotations

import pytest

from server.model.alerts import AlertBoard, AlertLevel

W, E = AlertLevel.WARNING, AlertLevel.ERROR


def test_a_repeat_counts_and_asks_again_a_persisting_condition_only_refreshes() -> None:
    board = AlertBoard()
    alert, changed = board.raise_alert("node:slam", E, "supervisor", "crashed", 1.0)
    assert changed and (alert.count, alert.active, alert.acknowledged) == (1, True, False)
    assert board.acknowledge("node:slam") and not board.acknowledge("node:slam")
    alert, _ = board.raise_alert("node:slam", E, "supervisor", "crashed again", 5.0)
    assert (alert.count, alert.acknowledged, alert.first_s, alert.last_s) == (2, False, 1.0, 5.0)

    board.raise_alert("pose:slam", W, "server", "stale for 2 s", 6.0, repeat=False)
    alert, changed = board.raise_alert("pose:slam", W, "server", "stale for 3 s", 7.0, repeat=False)
    assert changed and alert.count == 1 and alert.message == "stale for 3 s"
    _, changed = board.raise_alert("pose:slam", W, "server", "stale for 3 s", 8.0, repeat=False)
    assert not changed  # nothing an operator sees changed
    alert, _ = board.raise_alert("pose:slam", E, "server", "lost", 9.0, repeat=False)
    assert alert.count == 2  # a worse level is a new occurrence
    assert board.clear("pose:slam", "live again") and not board.clear("pose:slam")
    alert, _ = board.raise_alert("pose:slam", W, "server", "stale", 10.0, repeat=False)
    assert alert.count == 3 and alert.active  # after a clear it is a new occurrence


def test_clear_keeps_the_alert_and_acknowledge_all_and_unknown_keys() -> None:
    board = AlertBoard()
    board.raise_alert("a", W, "x", "one", 1.0, detail="line 1\nline 2")
    board.raise_alert("b", E, "x", "two", 2.0)
    board.clear("a", "over")
    a = board.get("a")
    assert a is not None and not a.active and a.message == "one; over"
    assert a.detail == "line 1\nline 2"
    assert board.acknowledge_all() == 2 and board.acknowledge_all() == 0
    with pytest.raises(KeyError):
        board.acknowledge("c")
    assert [x.key for x in board.alerts()] == ["a", "b"]


def test_trimming_drops_acknowledged_inactive_then_inactive_then_oldest() -> None:
    board = AlertBoard(max_alerts=3)
    for i, key in enumerate("abc"):
        board.raise_alert(key, W, "x", key, float(i))
    board.clear("a")
    board.clear("b")
    board.acknowledge("b")
    board.raise_alert("d", W, "x", "d", 4.0)
    assert [x.key for x in board.alerts()] == ["a", "c", "d"]  # b: inactive and seen
    board.raise_alert("e", W, "x", "e", 5.0)
    assert [x.key for x in board.alerts()] == ["c", "d", "e"]  # a: inactive
    board.raise_alert("f", W, "x", "f", 6.0)
    assert [x.key for x in board.alerts()] == ["d", "e", "f"]  # the oldest
