# Ten rovers in the warehouse (its map and hidden pallets: map.mission), starting along the south
# wall, each picking across the building from where it starts and coming back, so that their routes
# cross in every cross aisle. A fleet mission: `rover-planner plan` plans it; `rover-planner run` drives it.
name: warehouse_fleet10
description: "Ten rovers in the warehouse, picks across the building and back"
origin: {lat: -35.363262, lon: 149.165237, alt: 584.0}
map: {mission: warehouse.yaml}
vehicle: {radius_m: 0.35, speed_m_s: 1.5, accel_m_s2: 0.8, pivot_rate_deg_s: 45, wp_radius_m: 0.25}
vehicles:
  - {name: r1, start: [20, 4], start_heading: 0, goals: [[190, 26], [20, 4]]}
  - {name: r2, start: [40, 4], start_heading: 0, goals: [[190, 58], [40, 4]]}
  - {name: r3, start: [60, 4], start_heading: 0, goals: [[140, 108], [60, 4]]}
  - {name: r4, start: [80, 4], start_heading: 0, goals: [[124, 74], [80, 4]]}
  - {name: r5, start: [104, 4], start_heading: 0, goals: [[30, 108], [104, 4]]}
  - {name: r6, start: [116, 4], start_heading: 0, goals: [[70, 74], [116, 4]]}
  - {name: r7, start: [140, 4], start_heading: 0, goals: [[30, 58], [140, 4]]}
  - {name: r8, start: [170, 4], start_heading: 0, goals: [[48, 26], [170, 4]]}
  - {name: r9, start: [200, 4], start_heading: 0, goals: [[60, 90], [200, 4]]}
  - {name: r10, start: [220, 4], start_heading: 0, goals: [[124, 42], [220, 4]]}
