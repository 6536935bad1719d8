"""A sweep's results folder: one Parquet file per case under `cases/`, the spec beside them, kept logs and
generated worlds.

One file per case, written to a temporary name and renamed, is what makes a sweep appendable as cases
finish and resumable after any stop: a case is done exactly when its file exists, and a file that exists
is whole. DuckDB and pyarrow read the folder as one table (`cases/*.parquet`).

    RESULTS/spec.yaml               the spec as it was run
    RESULTS/cases/<case_id>.parquet one row each
    RESULTS/worlds/<mission>-<n>.yaml  each generated world's mission file (`rover-planner run` drives it)
    RESULTS/logs/<case_id>.mcap     with --logs

Example:
    >>> import tempfile
    >>> out = Path(tempfile.mkdtemp())
    >>> write_rows(out / "t.parquet", [{"a": 1, "b": None}], (("a", "int"), ("b", "str")))
    >>> read_rows(out / "t.parquet")
    [{'a': 1, 'b': None}]
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from rover_planner.common.errors import InputError


def arrow_schema(columns: Iterable[tuple[str, str]]) -> Any:
    """The pyarrow schema of (name, type) columns, type one of str, int, float, bool, time (UTC)."""
    import pyarrow as pa

    types = {"str": pa.string(), "int": pa.int64(), "float": pa.float64(), "bool": pa.bool_(),
             "time": pa.timestamp("us", tz="UTC")}
    return pa.schema([(name, types[kind]) for name, kind in columns])


def write_rows(path: Path, rows: list[dict[str, Any]], columns: Iterable[tuple[str, str]]) -> None:
    """`rows` as a Parquet file at `path`, whole or not at all (written beside it, then renamed)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = arrow_schema(columns)
    table = pa.Table.from_pylist([{k: r.get(k) for k in schema.names} for r in rows], schema=schema)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        pq.write_table(table, tmp)
        os.replace(tmp, path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise InputError(str(path), None, "", f"cannot write results: {e.strerror or e}") from None


def read_rows(path: Path) -> list[dict[str, Any]]:
    """Every row of a Parquet file or folder of them, as dicts."""
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


class ResultsDir:
    """The folder a sweep writes: `done()` says which cases it holds, `add()` adds one."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.cases = self.root / "cases"
        self.logs = self.root / "logs"
        self.worlds = self.root / "worlds"

    def create(self) -> None:
        try:
            self.cases.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise InputError(str(self.root), "--out", "", f"cannot create the results folder: {e.strerror}") from None

    def done(self) -> set[str]:
        """The ids of the cases already here."""
        if not self.cases.is_dir():
            return set()
        return {p.stem for p in self.cases.glob("*.parquet")}

    def sweep_name(self) -> str | None:
        """The name of the sweep whose cases are here (None: no case yet). A folder holds one sweep (`sweep`
        refuses another's spec), so one case file says it, however many there are."""
        first = next(self.cases.glob("*.parquet"), None) if self.cases.is_dir() else None
        if first is None:
            return None
        import pyarrow.parquet as pq

        return str(pq.read_table(first, columns=["sweep"]).column("sweep")[0])

    def failed(self) -> set[str]:
        """The ids of the cases here whose row has an error."""
        if not self.done():
            return set()
        import pyarrow.parquet as pq

        t = pq.read_table(self.cases, columns=["case_id", "error"]).to_pylist()
        return {r["case_id"] for r in t if r["error"]}

    def add(self, row: dict[str, Any], columns: Iterable[tuple[str, str]], log: bytes | None = None) -> None:
        if log is not None:
            self.logs.mkdir(exist_ok=True)
            (self.logs / f"{row['case_id']}.mcap").write_bytes(log)
        write_rows(self.cases / f"{row['case_id']}.parquet", [row], columns)

    def write_text(self, name: str, text: str) -> None:
        path = self.root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)

    def check(self) -> None:
        """Raise InputError unless this is a results folder with at least one case."""
        if not self.done():
            raise InputError(str(self.root), None, "", "no sweep results here (expected cases/*.parquet)")
