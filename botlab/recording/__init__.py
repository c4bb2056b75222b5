"""Record, replay and Foxglove: LCM event logs on demand, a timeline to seek in, MCAP and live.

Pure parts (no LCM, no sockets, no wall clock): `eventlog` (the lcm-logger file format),
`index` (what a log holds), `timeline` (the state at a time), `pacing` (replay timing and
the channels replay never sends), `lcmjson` and `foxglove_convert` (messages for Foxglove).
Adapters at the edges: `recorder` (bus → file), `catalog` (a folder of recordings),
`player` (file → bus), `mcap_export`, `foxglove_live` (bus → Foxglove WebSocket) and
`convert`. See docs/recording.md.
"""
