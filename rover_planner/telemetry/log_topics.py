"""The names of a log's own topics and schemas, shared by the recorder and the readers (Foxglove's are in
`foxglove_messages.FOXGLOVE_SCHEMAS`).

Example:
    >>> RAW_TOPIC, EVENTS_TOPIC
    ('/mavlink/raw', '/planner/events')
"""

RAW_TOPIC = "/mavlink/raw"
RAW_SCHEMA = "rover_planner.MavlinkFrame"
EVENTS_TOPIC = "/planner/events"
EVENTS_SCHEMA = "rover_planner.PlannerEvent"
