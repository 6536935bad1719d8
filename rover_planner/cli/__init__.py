"""The `rover-planner` command line: arguments, one-line errors and exit codes, printed results.

May import: every other layer.
"""
