"""Imported once by a forkserver that starts simulators (rover_planner's sweep workers): the program, and its
compiled kernels loaded, so that each simulator forked from it starts in milliseconds rather than the half
second of CPU a fresh `python -m sitl_stub` spends importing numba and loading the kernels from its cache.

Importing this module is its whole purpose (multiprocessing's `set_forkserver_preload` takes module names).

    >>> import sitl_stub.forkserver_preload
"""

from __future__ import annotations

import sitl_stub.cli  # noqa: F401  (what `python -m sitl_stub` runs)
from sitl_stub.world import warm_up

warm_up()
