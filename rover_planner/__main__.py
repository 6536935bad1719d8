"""`python -m rover_planner` is the `rover-planner` command."""

from rover_planner.cli.main import main

raise SystemExit(main())
