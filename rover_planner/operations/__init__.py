"""The jobs on top: a mission run (upload, drive, replan), one drive end to end, serving beside a
ground station, compare, and the bundled simulator as a child process.

May import: `common`, `planning`, `mission`, `mavlink`, `telemetry`.
"""
