"""Aligned plain-text tables for the summaries the commands print.

Example:
    >>> print("\\n".join(text_table(["log", "turns"], [["a.mcap", "4"], ["long.mcap", "12"]])))
    log        turns
    a.mcap         4
    long.mcap     12
"""

from __future__ import annotations


def text_table(heads: list[str], rows: list[list[str]], left: int = 1) -> list[str]:
    """The lines of a table: the first `left` columns flush left (names), the others flush right (figures)."""
    widths = [max([len(h), *(len(r[i]) for r in rows)]) for i, h in enumerate(heads)]

    def line(cells: list[str]) -> str:
        return "  ".join(c.ljust(w) if i < left else c.rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths, strict=True))).rstrip()

    return [line(heads), *(line(r) for r in rows)]
