# Four rovers in the warehouse (its map and hidden pallets: map.mission), each picking in another bay
# than the one it starts by, so that their routes cross in the cross aisles and the dock aisle.
# A fleet mission: `rover-planner plan missions/warehouse_fleet4.yaml` plans it; `rover-planner run` drives it.
name: warehouse_fleet4
description: "Four rovers in the warehouse, picks that cross each other's aisles"
origin: {lat: -35.363262, lon: 149.165237, alt: 584.0}
map: {mission: warehouse.yaml}
vehicle: {radius_m: 0.35, speed_m_s: 1.5, accel_m_s2: 0.8, pivot_rate_deg_s: 45, wp_radius_m: 0.25}
vehicles:
  - {name: r1, sysid: 1, start: [104, 4], start_heading: 0, goals: [[190, 40], [104, 4]]}
  - {name: r2, sysid: 2, start: [116, 4], start_heading: 0, goals: [[48, 42], [116, 4]]}
  - {name: r3, sysid: 3, start: [40, 108], start_heading: 90, goals: [[124, 90], [190, 72]]}
  - {name: r4, sysid: 4, start: [200, 108], start_heading: 270, goals: [[48, 74], [40, 26]]}
