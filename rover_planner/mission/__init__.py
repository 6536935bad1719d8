"""A mission on Earth: the mission file schema, the map file loaders, the WGS84 geo-reference, the
planned mission with lat/lon waypoints, and what the planner writes out (waypoint files, PNG).

May import: `common`, `planning`.
"""
