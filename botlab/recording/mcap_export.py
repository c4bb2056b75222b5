"""An LCM event log as an MCAP file Foxglove opens with no configuration (foxglove-sdk writer).

Topics are those of `foxglove_convert`; log and publish times are the LCM log's receive times.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import foxglove

from botlab.recording.eventlog import EventLogReader
from botlab.recording.foxglove_convert import FoxgloveConverter
from botlab.recording.foxglove_sink import FoxgloveSink


@dataclass(frozen=True)
class ExportResult:
    """What an export wrote.

    Attributes:
        path: The MCAP file.
        events: LCM events read.
        messages: MCAP messages written, per topic.
        undecodable: LCM messages that did not decode (kept raw only), per channel.
        skipped_bytes: Garbage in the LCM log, skipped.
    """

    path: Path
    events: int
    messages: dict[str, int] = field(default_factory=dict)
    undecodable: dict[str, int] = field(default_factory=dict)
    skipped_bytes: int = 0


def export_mcap(
    log_path: str | Path,
    mcap_path: str | Path,
    *,
    laser_offset_x_m: float = 0.0,
    include_raw: bool = True,
    overwrite: bool = False,
) -> ExportResult:
    """Write `mcap_path` from the LCM log `log_path` (messages in receive-time order).

    Raises:
        FileExistsError: when `mcap_path` exists and `overwrite` is False.
    """
    mcap_path = Path(mcap_path)
    if mcap_path.exists() and not overwrite:
        raise FileExistsError(f"{mcap_path} exists")
    converter = FoxgloveConverter(laser_offset_x_m=laser_offset_x_m, include_raw=include_raw)
    context = foxglove.Context()
    events = 0
    with EventLogReader(log_path) as reader:
        headers = sorted(reader.headers(), key=lambda h: h.timestamp_us)
        with foxglove.open_mcap(mcap_path, allow_overwrite=True, context=context) as writer:
            writer.write_metadata("botlab", {"source": Path(log_path).name})
            sink = FoxgloveSink(context)
            for header in headers:
                time_ns = header.timestamp_us * 1000
                sink.log_all(
                    converter.convert(header.channel, reader.read_data(header), time_ns), time_ns
                )
                events += 1
            messages = dict(sink.messages)
            sink.close()
        skipped = reader.skipped_bytes
    return ExportResult(mcap_path, events, messages, dict(converter.dropped), skipped)
