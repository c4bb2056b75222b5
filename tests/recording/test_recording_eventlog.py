"""The event log format: what BotLab writes, LCM reads, and the other way round."""

from __future__ import annotations

from pathlib import Path

import lcm
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from botlab.recording.eventlog import EventLogReader, EventLogWriter, encode_event

EVENTS = [
    (1_700_000_000_000_000, "LIDAR", b"\x01" * 300),
    (1_700_000_000_020_000, "MBOT_ODOMETRY", b"abc"),
    (1_700_000_000_020_001, "EMPTY", b""),
    (1_700_000_000_500_000, "LIDAR", bytes(range(256)) * 4),
]


def write_ours(path: Path) -> None:
    with path.open("wb") as file:
        writer = EventLogWriter(file)
        for timestamp_us, channel, data in EVENTS:
            writer.write(timestamp_us, channel, data)
        writer.close()


def test_lcm_reads_what_botlab_writes(tmp_path: Path) -> None:
    path = tmp_path / "ours.lcm"
    write_ours(path)
    events = list(lcm.EventLog(str(path), "r"))
    assert [(e.timestamp, e.channel, e.data) for e in events] == EVENTS
    assert [e.eventnum for e in events] == [0, 1, 2, 3]


def test_botlab_reads_what_lcm_writes(tmp_path: Path) -> None:
    path = tmp_path / "theirs.lcm"
    log = lcm.EventLog(str(path), "w")
    for timestamp_us, channel, data in EVENTS:
        log.write_event(timestamp_us, channel, data)
    log.close()
    with EventLogReader(path) as reader:
        got = [(e.timestamp_us, e.channel, e.data) for e in reader.events()]
        headers = list(reader.headers())
        assert got == EVENTS
        assert [h.data_size for h in headers] == [len(d) for _t, _c, d in EVENTS]
        third = reader.event_at(headers[2].offset)
        assert third.channel == "EMPTY" and headers[-1].end == reader.size()


def test_a_truncated_tail_is_ignored_and_counted(tmp_path: Path) -> None:
    path = tmp_path / "crashed.lcm"
    write_ours(path)
    whole = path.read_bytes()
    last = encode_event(3, *EVENTS[3])
    path.write_bytes(whole[: len(whole) - len(last) + 40])
    with EventLogReader(path) as reader:
        assert [e.channel for e in reader.events()] == ["LIDAR", "MBOT_ODOMETRY", "EMPTY"]
        assert reader.truncated_bytes == 40 and reader.skipped_bytes == 0
    assert len(list(lcm.EventLog(str(path), "r"))) == 3


def test_garbage_between_events_is_skipped_up_to_the_next_sync_word(tmp_path: Path) -> None:
    path = tmp_path / "dirty.lcm"
    records = [encode_event(i, *event) for i, event in enumerate(EVENTS)]
    noise = b"\x00\xed\xa1\xda\x01\xff\xff" + b"junk" * 10
    path.write_bytes(noise + records[0] + noise + b"".join(records[1:]))
    with EventLogReader(path) as reader:
        assert [(e.timestamp_us, e.channel, e.data) for e in reader.events()] == EVENTS
        assert reader.skipped_bytes == 2 * len(noise)


def test_bad_channel_names_are_refused() -> None:
    with pytest.raises(ValueError, match="channel name"):
        encode_event(0, 0, "", b"")
    with pytest.raises(ValueError, match="channel name"):
        encode_event(0, 0, "X" * 300, b"")


@settings(max_examples=150, deadline=None)
@given(st.lists(st.binary(max_size=80), max_size=6), st.binary(max_size=60))
def test_any_bytes_between_events_never_break_the_reader(
    tmp_path_factory: pytest.TempPathFactory, noise: list[bytes], tail: bytes
) -> None:
    """Garbage anywhere (even half a header) costs only the garbage, counted, never a crash."""
    path = tmp_path_factory.mktemp("fuzz") / "noisy.lcm"
    records = [encode_event(i, *event) for i, event in enumerate(EVENTS)]
    chunks = []
    for k, record in enumerate(records):
        chunks += [noise[k] if k < len(noise) else b"", record]
    path.write_bytes(b"".join(chunks) + tail)
    with EventLogReader(path) as reader:
        got = [(e.timestamp_us, e.channel, e.data) for e in reader.events()]
        assert all(h.end <= reader.size() for h in reader.headers())
        assert reader.skipped_bytes + reader.truncated_bytes <= len(path.read_bytes())
    if not any(b"\xed\xa1\xda\x01" in chunk for chunk in [*noise, tail]):
        assert got == EVENTS  # garbage without a sync word costs nothing but itself
        assert reader.skipped_bytes + reader.truncated_bytes == sum(map(len, noise[:4])) + len(tail)
