"""Campaign results on disk: one Parquet pair per run, written atomically, the consolidated
tables, and the lock that keeps one campaign per directory.

A per-run file is trusted only if it reads, has the campaign's schema (the columns of the
run's record, with their types: :func:`record_problem`) and names its own run (scenario,
index, seed and configuration hash). Anything else, a file cut short, forged, or copied from
another run, is moved aside into ``damaged/`` (kept, not deleted) and its run is redone."""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import os
from pathlib import Path
from typing import TYPE_CHECKING, Iterator

import pyarrow as pa
import pyarrow.parquet as pq

from testbed.inputs import path_kind
from testbed.outputs import move_no_replace, remove_stale_temporaries, write_bytes_atomic
from testbed.run.results import RunSummary

if TYPE_CHECKING:  # the spec is only named here; execute writes through this module
    from testbed.campaign.execute import RunSpec

LOCK_FILE = ".lock"
DAMAGED_DIR = "damaged"  # where per-run files that cannot be trusted are moved
#: What each entry of a campaign directory must be when it exists (True: a folder).
LAYOUT = {"runs": True, DAMAGED_DIR: True, LOCK_FILE: False, "summary.parquet": False, "series.parquet": False}
#: What :func:`run_state` reports for a planned run.
RUN_STATES = ("missing", "completed", "failed", "damaged")
STATUSES = ("completed", "failed")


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
    out_dir = check_layout(out_dir)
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


def check_layout(out_dir: str | Path) -> Path:
    """``out_dir`` as a campaign directory: each entry of :data:`LAYOUT` that exists is a folder
    or a regular file as it should be (ValueError naming it otherwise)."""
    out_dir = Path(out_dir)
    kind = path_kind(out_dir)
    if kind not in ("a directory", "missing"):
        raise ValueError(f"campaign directory {out_dir} is {kind or 'a file'}; give another --out")
    for name, folder in LAYOUT.items():
        kind = path_kind(out_dir / name)
        if kind != "missing" and kind != ("a directory" if folder else None):
            raise ValueError(f"campaign directory {out_dir}: {name} is {kind or 'a file'}, not "
                             f"{'a folder' if folder else 'a regular file'}; move it away, or give another --out")
    return out_dir


def write_atomic(table: pa.Table, path: Path) -> None:
    """Write Parquet so that a file that exists is whole, even if the process dies mid-write
    (a campaign's own files: replaced when a run is redone or the tables are consolidated)."""
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    write_bytes_atomic(path, sink.getvalue().to_pybytes(), replace=True)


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


def _text(kind) -> bool:
    return pa.types.is_string(kind) or pa.types.is_large_string(kind)


def _numeric(kind) -> bool:
    return pa.types.is_floating(kind) or pa.types.is_integer(kind) or pa.types.is_null(kind)


def _scalar(kind) -> bool:
    return _numeric(kind) or _text(kind) or pa.types.is_boolean(kind)


_TYPES = {"str": _text, "int": pa.types.is_integer, "float": _numeric, "list": _numeric, "dict": _scalar}
#: RunSummary fields as summary columns: name -> (type test, None allowed), as :func:`_record` writes them
SUMMARY_FIELDS = {f.name: (_TYPES[f.type.split("|")[0].strip()], "None" in f.type)
                  for f in dataclasses.fields(RunSummary) if f.name not in ("scenario", "seed", "status", "wall_s")}


def _summary_problem(table: pa.Table, spec: RunSpec) -> str | None:
    """What is wrong with a per-run summary table, or None: one row naming this run, with
    the columns of its record (key, draws, summary fields; lists as ``name_1..name_n``)."""
    if table.num_rows != 1:
        return f"{table.num_rows} rows"
    row = table.to_pylist()[0]
    own = {"scenario": spec.scenario.name, "run": spec.index, "seed": spec.seed, "config_hash": spec.config_hash}
    for name, value in own.items():
        if row.get(name) != value:
            return f"{name} is {row.get(name)!r}, not this run's {value!r}"
    if row.get("status") not in STATUSES:
        return f"status {row.get('status')!r}"
    expected = {"scenario": _text, "run": pa.types.is_integer, "seed": pa.types.is_integer, "config_hash": _text,
                "status": _text, "error": lambda k: _text(k) or pa.types.is_null(k), "wall_s": _numeric}
    expected |= {c: _numeric for c in spec.draws.columns()}
    missing = [c for c in expected if c not in row]
    seen = set()
    for name in table.column_names:
        # A list is flattened to name_1..name_n, a section (dict) to name_key: the longest field it extends.
        field = name if name in SUMMARY_FIELDS else max((f for f in SUMMARY_FIELDS if name.startswith(f + "_")),
                                                        key=len, default=name)
        test, optional = (expected[name], False) if name in expected else SUMMARY_FIELDS.get(field, (None, False))
        kind = table.schema.field(name).type
        if test is None:
            return f"column {name!r} is not one of a run's"
        if not (test(kind) or (optional and pa.types.is_null(kind))):
            return f"column {name!r} holds {kind}"
        seen.add(field)
    if row["status"] == "completed":
        missing += [f for f in SUMMARY_FIELDS if f not in seen]
    return f"no column {missing[0]!r}" if missing else None


def _series_problem(table: pa.Table, spec: RunSpec) -> str | None:
    """What is wrong with a per-run series table, or None: this run's rows in time order, the
    series' columns."""
    n = spec.scenario.spacecraft.n_wheels
    columns = ["scenario", "run", "t", "param_error_norm", *(f"axis_error_deg_{i + 1}" for i in range(n)),
               "excitation_norm", "momentum_error_norm", "trace_P", "max_sigma"]
    if sorted(table.column_names) != sorted(columns):
        return f"columns {', '.join(table.column_names)[:80]}"
    if not (_text(table.schema.field("scenario").type) and all(_numeric(table.schema.field(c).type)
                                                                for c in columns[1:])):
        return "column types"
    if table.num_rows == 0 or set(table["scenario"].to_pylist()) != {spec.scenario.name} \
            or set(table["run"].to_pylist()) != {spec.index}:
        return "rows of another run"
    t = table["t"].to_numpy(zero_copy_only=False)
    return None if (t[1:] > t[:-1]).all() else "times not increasing"


def record_problem(runs_dir: Path, spec: RunSpec) -> str | None:
    """Why the run's files cannot be trusted (they do not read, are not regular files, have
    another schema or name another run), or None."""
    path, series = summary_path(runs_dir, spec), series_path(runs_dir, spec)
    try:
        kind = path_kind(path)
        if kind is not None:
            return f"{path.name} is {kind}"
        problem = _summary_problem(pq.read_table(path), spec)
        if problem is not None:
            return f"{path.name}: {problem}"
        status = pq.read_table(path, columns=["status"])["status"][0].as_py()
        kind = path_kind(series)
        if status == "completed" or kind != "missing":  # a completed run has its series
            problem = _series_problem(pq.read_table(series), spec) if kind is None else f"is {kind}"
            return None if problem is None else f"{series.name}: {problem}"
    except (pa.ArrowException, OSError) as e:
        return f"does not read ({' '.join(str(e).split())[:80]})"
    return None


def run_state(runs_dir: Path, spec: RunSpec) -> str:
    """One of :data:`RUN_STATES`: no summary yet; completed (summary and series read back and
    are this run's); failed; or damaged (:func:`record_problem`). Only a completed run is
    skipped when a campaign resumes."""
    path = summary_path(runs_dir, spec)
    if path_kind(path) == "missing":
        return "missing"
    if record_problem(runs_dir, spec) is not None:
        return "damaged"
    return pq.read_table(path, columns=["status"])["status"][0].as_py()


def set_aside(runs_dir: Path, spec: RunSpec) -> list[Path]:
    """Move the run's files into ``damaged/`` beside ``runs/`` (a number appended where a
    name is taken: nothing is overwritten); return where they went."""
    folder = runs_dir.parent / DAMAGED_DIR
    folder.mkdir(exist_ok=True)
    moved = []
    for path in (summary_path(runs_dir, spec), series_path(runs_dir, spec)):
        if path_kind(path) == "missing":
            continue
        for n in range(1000):
            target = folder / (path.name if n == 0 else f"{path.name}.{n}")
            try:
                move_no_replace(path, target)
            except FileExistsError:
                continue
            moved.append(target)
            break
    return moved


def clean_runs_dir(runs_dir: Path) -> None:
    """Remove the temporaries that writers killed outright left in ``runs/``: once per campaign,
    not per write (the folder holds two files per run)."""
    remove_stale_temporaries(runs_dir)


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
