# Two rovers swapping the ends of a corridor one rover wide, with a bay off its middle: planned
# independently they meet head-on; planned together one waits in the bay while the other passes.
# A fleet mission (vehicles:): `rover-planner plan` plans it; `rover-planner run` drives it.
name: corridor_swap
description: "Head-on swap down a 1 m corridor with a passing bay: two rovers planned together"
origin: {lat: -35.363262, lon: 149.165237, alt: 584.0}
map:
  resolution: 0.25
  ascii: |
    ##################################
    ##############.....###############
    ##############.....###############
    ##############.....###############
    ##############.....###############
    ##############.....###############
    ##############.....###############
    ##############.....###############
    ##############.....###############
    ##############.....###############
    ##############.....###############
    ..................................
    ..................................
    ..................................
    ..................................
    ##################################
vehicle: {radius_m: 0.35, speed_m_s: 1.5, accel_m_s2: 0.8, pivot_rate_deg_s: 45}
vehicles:
  - {name: west, sysid: 1, start: [1, 2], start_heading: 90, goal: [32, 2]}
  - {name: east, sysid: 2, start: [32, 2], start_heading: 270, goal: [1, 2]}
