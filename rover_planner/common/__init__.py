"""What every layer shares: the error classes and their exit codes, the one-line argument parser, text tables.

May import: nothing of rover_planner (the standard library only).
"""
