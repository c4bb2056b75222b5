"""Foxglove channels in one `foxglove.Context`, created on first use of a topic.

The same sink feeds an MCAP writer (export) or a WebSocket server (live): whatever the context
is bound to receives what `log` writes.
"""

from __future__ import annotations

from typing import Any

import foxglove
import foxglove.channels

from botlab.recording.foxglove_convert import LCM_ENCODING, JsonOut, Out, RawOut, TypedOut


class FoxgloveSink:
    """Logs converter outputs onto channels of `context`, counting messages per topic."""

    def __init__(self, context: foxglove.Context) -> None:
        self.context = context
        self._channels: dict[str, Any] = {}
        self.messages: dict[str, int] = {}

    def log(self, out: Out, time_ns: int) -> None:
        channel = self._channels.get(out.topic)
        if channel is None:
            channel = self._channels[out.topic] = self._create(out)
        if isinstance(out, TypedOut):
            channel.log(out.message, log_time=time_ns)
        elif isinstance(out, JsonOut):
            channel.log(out.value, log_time=time_ns)
        else:
            channel.log(out.data, log_time=time_ns)
        self.messages[out.topic] = self.messages.get(out.topic, 0) + 1

    def log_all(self, outs: list[Out], time_ns: int) -> None:
        for out in outs:
            self.log(out, time_ns)

    def _create(self, out: Out) -> Any:
        if isinstance(out, TypedOut):
            channel_class = getattr(foxglove.channels, f"{type(out.message).__name__}Channel")
            return channel_class(out.topic, context=self.context)
        if isinstance(out, JsonOut):
            return foxglove.Channel(out.topic, schema=out.schema, context=self.context)
        assert isinstance(out, RawOut)
        schema = foxglove.Schema(
            name=out.schema_name, encoding=LCM_ENCODING, data=out.definition.encode()
        )
        return foxglove.Channel(
            out.topic, schema=schema, message_encoding=LCM_ENCODING, context=self.context
        )

    def close(self) -> None:
        for channel in self._channels.values():
            channel.close()
        self._channels.clear()
