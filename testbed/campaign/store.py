"""Campaign results on disk: one Parquet pair per run, written atomically, and the consolidated tables."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import pyarrow as pa
import pyarrow.parquet as pq

if TYPE_CHECKING:  # the spec is only named here; execute writes through this module
    from testbed.campaign.execute import RunSpec


def write_atomic(table: pa.Table, path: Path) -> None:
    """Write Parquet so that a file that exists is whole, even if the process dies mid-write."""
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def summary_path(runs_dir: Path, spec: RunSpec) -> Path:
    return runs_dir / f"{spec.key}.summary.parquet"


def series_path(runs_dir: Path, spec: RunSpec) -> Path:
    return runs_dir / f"{spec.key}.series.parquet"


def write_record(runs_dir: Path, spec: RunSpec, record: dict) -> None:
    # The summary goes last: its presence says the run's files are complete.
    if record["series"] is not None:
        write_atomic(pa.table(record["series"]), series_path(runs_dir, spec))
    summary = pa.Table.from_pylist([record["summary"]])
    # Text even when empty, so that every run's file agrees on the column's type.
    summary = summary.set_column(summary.schema.get_field_index("error"), "error", summary["error"].cast(pa.string()))
    write_atomic(summary, summary_path(runs_dir, spec))


def completed(runs_dir: Path, spec: RunSpec) -> bool:
    path = summary_path(runs_dir, spec)
    return path.is_file() and pq.read_table(path, columns=["status"])["status"][0].as_py() == "completed"


def _concat(paths: list[Path]) -> pa.Table | None:
    """One table from per-run files; a column missing from some (e.g. from a failed run) is null there."""
    tables = [pq.read_table(p) for p in paths]
    return pa.concat_tables(tables, promote_options="permissive") if tables else None


def consolidate(specs: list[RunSpec], out_dir: Path) -> tuple[Path | None, Path | None]:
    """Write ``summary.parquet`` and ``series.parquet`` of the planned runs that have results.

    Rows are in plan order. Returns the paths written (None for a table with no rows).
    """
    runs_dir = out_dir / "runs"
    written = []
    for name, path_of in (("summary", summary_path), ("series", series_path)):
        table = _concat([p for p in (path_of(runs_dir, s) for s in specs) if p.is_file()])
        if table is None:
            written.append(None)
            continue
        write_atomic(table, out_dir / f"{name}.parquet")
        written.append(out_dir / f"{name}.parquet")
    return written[0], written[1]
