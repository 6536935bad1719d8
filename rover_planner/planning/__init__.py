"""The pure core: grids, moves, the searches (A*, Amended A*, the paper's method), routes, and the
waypoints a vehicle drives clear. Numpy arrays in, arrays and dataclasses out: no I/O, no sockets,
no printing.

May import: `common`.
"""
