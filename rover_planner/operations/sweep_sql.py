"""Questions about sweep results and log indexes, answered by DuckDB over their Parquet files.

Each table is a view over a Parquet file or a folder of them (`cases` for a sweep, `logs` for a logs
index), so a query reads only the columns it names. A query DuckDB refuses is an InputError (exit 2)
with DuckDB's own first line.

Example:
    >>> import tempfile
    >>> from pathlib import Path
    >>> from rover_planner.operations.sweep_results import write_rows
    >>> d = Path(tempfile.mkdtemp())
    >>> write_rows(d / "t.parquet", [{"a": 1}, {"a": 2}], [("a", "int")])
    >>> query({"t": d / "t.parquet"}, "SELECT sum(a) AS total FROM t")
    (['total'], [(3,)])
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

from rover_planner.common.errors import InputError
from rover_planner.common.text_table import text_table


def connect(tables: dict[str, Path]) -> Any:
    """An in-memory DuckDB connection with a view per table over its Parquet file(s)."""
    import duckdb

    con = duckdb.connect()
    for name, path in tables.items():
        source = str(Path(path) / "*.parquet") if Path(path).is_dir() else str(path)
        con.execute(f"CREATE VIEW {name} AS SELECT * FROM read_parquet('{_quoted(source)}', union_by_name = true)")
    return con


def _quoted(text: str) -> str:
    return text.replace("'", "''")


def query(tables: dict[str, Path], sql: str, con: Any = None) -> tuple[list[str], list[tuple[Any, ...]]]:
    """Run `sql` over `tables`; its column names and rows."""
    import duckdb

    con = con or connect(tables)
    try:
        rel = con.execute(sql)
    except duckdb.Error as e:
        raise InputError("--sql", None, "", str(e).strip().splitlines()[0]) from None
    if rel.description is None:
        return [], []
    return [d[0] for d in rel.description], rel.fetchall()


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def print_query(tables: dict[str, Path], sql: str, fmt: str = "table") -> str:
    """The query's result as text: an aligned table, CSV, or JSON (a list of objects)."""
    heads, rows = query(tables, sql)
    if fmt == "json":
        return json.dumps([dict(zip(heads, r, strict=True)) for r in rows], default=str)
    if fmt == "csv":
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(heads)
        w.writerows(rows)
        return buf.getvalue().rstrip("\n")
    if not heads:
        return ""
    return "\n".join(text_table(heads, [[_cell(v) for v in r] for r in rows])) + f"\n({len(rows)} rows)"
