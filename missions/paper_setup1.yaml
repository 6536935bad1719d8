# The paper's first experiment: a 10x10 grid, robot at (0, 0), two wall obstacles.
name: paper_setup1
description: "Amended A* paper, setup 1: obstacle 1 (2,4)-(4,2), obstacle 2 (2,5)-(6,5), target (7,6)"
origin: {lat: -35.363262, lon: 149.165237, alt: 584.0}   # ArduPilot SITL's default home (CMAC)
map:
  size: [10, 10]
  resolution: 1.0
  obstacles:
    - segment: [[2, 4], [4, 2]]
    - segment: [[2, 5], [6, 5]]
start: [0, 0]
goal: [7, 6]
planner: {algorithm: amended, connectivity: 4, turn_cost_m: auto}
# tracking_m 0: routes may run beside the walls, as in the paper's figures.
vehicle: {radius_m: 0.3, speed_m_s: 1.0, accel_m_s2: 1.0, pivot_rate_deg_s: 60, wp_radius_m: 0.3, tracking_m: 0}
