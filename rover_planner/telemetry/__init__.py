"""Telemetry to MCAP and back: the recorder, Foxglove messages and schemas, what a run publishes,
the log reader, analysis, report, playback and tlog.

May import: `common`, `planning`, `mission`, `mavlink`.
"""
