"""What every layer shares: the error classes and their exit codes, the one-line argument parser, text tables."""
