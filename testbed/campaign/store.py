"""Campaign results on disk: one Parquet pair per run, written atomically, the consolidated
tables, and the lock that keeps one campaign per directory."""

from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path
from typing import TYPE_CHECKING, Iterator

import pyarrow as pa
import pyarrow.parquet as pq

from testbed.outputs import write_bytes_atomic

if TYPE_CHECKING:  # the spec is only named here; execute writes through this module
    from testbed.campaign.execute import RunSpec

LOCK_FILE = ".lock"
#: What :func:`run_state` reports for a planned run.
RUN_STATES = ("missing", "completed", "failed", "damaged")


class CampaignBusyError(RuntimeError):
    """Another campaign holds the directory's lock."""


_held_locks: dict[Path, int] = {}  # directory -> nesting depth, in this process


@contextlib.contextmanager
def campaign_lock(out_dir: str | Path) -> Iterator[Path]:
    """Hold an exclusive lock (``fcntl.flock`` on ``out_dir/.lock``) for the block.

    Nested use in one process shares the lock; another process gets
    :class:`CampaignBusyError` naming the holder's pid. The lock goes with the process, so
    a campaign killed outright leaves nothing to clean up.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    key = out_dir.resolve()
    if key in _held_locks:
        _held_locks[key] += 1
        try:
            yield out_dir
        finally:
            _held_locks[key] -= 1
        return
    f = open(out_dir / LOCK_FILE, "a+")
    try:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            holder = f.read().strip() or "another process"
            raise CampaignBusyError(f"campaign directory {out_dir} is in use by another campaign ({holder}); "
                                    "wait for it to finish or give another --out") from None
        f.seek(0)
        f.truncate()
        f.write(f"pid {os.getpid()}\n")
        f.flush()
        _held_locks[key] = 1
        try:
            yield out_dir
        finally:
            del _held_locks[key]
            fcntl.flock(f, fcntl.LOCK_UN)
    finally:
        f.close()


def write_atomic(table: pa.Table, path: Path) -> None:
    """Write Parquet so that a file that exists is whole, even if the process dies mid-write."""
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    write_bytes_atomic(path, sink.getvalue().to_pybytes())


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


def run_state(runs_dir: Path, spec: RunSpec) -> str:
    """One of :data:`RUN_STATES`: no summary yet; completed (summary and series read back);
    failed; or damaged (a file that exists but does not read back, e.g. cut short by a full
    disk or another program). Only a completed run is skipped when a campaign resumes."""
    path = summary_path(runs_dir, spec)
    if not path.is_file():
        return "missing"
    try:
        status = pq.read_table(path, columns=["status"])["status"][0].as_py()
        series = series_path(runs_dir, spec)
        if status == "completed" or series.is_file():  # a completed run has its series
            pq.read_table(series)
    except (pa.ArrowException, OSError, KeyError, IndexError):
        return "damaged"
    return "completed" if status == "completed" else "failed"


def _concat(paths: list[Path]) -> pa.Table | None:
    """One table from per-run files; a column missing from some (e.g. from a failed run) is null there."""
    tables = [pq.read_table(p) for p in paths]
    return pa.concat_tables(tables, promote_options="permissive") if tables else None


def consolidate(specs: list[RunSpec], out_dir: Path) -> tuple[Path | None, Path | None]:
    """Write ``summary.parquet`` and ``series.parquet`` of the planned runs that have results.

    Rows are in plan order; runs whose files do not read back (:func:`run_state` "damaged")
    are left out. Returns the paths written (None for a table with no rows).
    """
    runs_dir = out_dir / "runs"
    present = [s for s in specs if run_state(runs_dir, s) in ("completed", "failed")]
    written = []
    for name, path_of in (("summary", summary_path), ("series", series_path)):
        table = _concat([p for p in (path_of(runs_dir, s) for s in present) if p.is_file()])
        if table is None:
            written.append(None)
            continue
        write_atomic(table, out_dir / f"{name}.parquet")
        written.append(out_dir / f"{name}.parquet")
    return written[0], written[1]
