# The paper's three set-ups (missions/paper_setup1..3.yaml), 100 generated worlds each, in the paper's
# unknown environment: the planner starts knowing nothing, and each world adds two hidden obstacles to
# the set-up's walls. astar against amended against the paper's literal method: 900 lock-stepped drives.
# `rover-planner sweep missions/sweeps/paper_unknown.yaml --out results/paper_unknown`; docs/paper.md
# shows its report.
name: paper_unknown
description: "Amended A* paper, Table 1 over 300 generated worlds, known none"
missions:
  - generate: &worlds
      base: ../paper_setup1.yaml
      worlds: 100
      obstacles: 2
      shapes: [{rect: [1, 2]}, {rect: [2, 2]}, {segment: 2}]
      seed: 1
  - generate: {<<: *worlds, base: ../paper_setup2.yaml}
  - generate: {<<: *worlds, base: ../paper_setup3.yaml}
algorithms: [astar, amended, paper]
known: none
timeout_s: 300
