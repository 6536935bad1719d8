# The paper's third experiment: one long diagonal wall between robot and target.
name: paper_setup3
description: "Amended A* paper, setup 3: obstacle (3,6)-(5,1), target (6,4)"
origin: {lat: -35.363262, lon: 149.165237, alt: 584.0}
map:
  size: [10, 10]
  resolution: 1.0
  obstacles:
    - segment: [[3, 6], [5, 1]]
start: [0, 0]
goal: [6, 4]
planner: {algorithm: amended, connectivity: 4, turn_cost_m: auto}
# tracking_m 0: routes may run beside the walls, as in the paper's figures.
vehicle: {radius_m: 0.3, speed_m_s: 1.0, accel_m_s2: 1.0, pivot_rate_deg_s: 60, wp_radius_m: 0.3, tracking_m: 0}
