"""Campaign stores are trusted only as far as they check: a per-run file that does not read,
has another schema, or names another run is moved aside (kept) and its run redone; a store
whose entries are of the wrong kind, or a summary the report cannot use, is refused in one line."""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings, strategies as st

from testbed.campaign.execute import execute_run, run_specs
from testbed.campaign.report import load_results
from testbed.campaign.spec import Campaign
from testbed.campaign.store import (LAYOUT, check_layout, consolidate, record_problem, run_state, series_path,
                                    set_aside, summary_path, write_record)
from testbed.config import get_scenario

ROOT = Path(__file__).resolve().parents[3]
CAMPAIGN = Campaign("trust", (get_scenario("paper-fig18").replace(duration=2.0),), runs=3, seed=5, plant="analytic",
                    series_interval=1.0)
SPECS = run_specs(CAMPAIGN)


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """A campaign directory with every run's files written as the campaign writes them."""
    out = tmp_path_factory.mktemp("store")
    (out / "runs").mkdir()
    for spec in SPECS:
        write_record(out / "runs", spec, execute_run(spec))
    consolidate(SPECS, out)
    return out


def copy_of(store, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("copy") / "c"
    shutil.copytree(store, out)
    return out


def forge(path: Path, name: str, value) -> None:
    t = pq.read_table(path)
    i = t.schema.get_field_index(name)
    column = pa.array([value] * t.num_rows)
    t = t.set_column(i, name, column) if i >= 0 else t.append_column(name, column)
    pq.write_table(t, path)


DAMAGES = {
    "a column of another type": lambda p, other: forge(p, "param_error_norm", "0.1"),
    "another run's file copied over it": lambda p, other: shutil.copy(other, p),
    "another seed": lambda p, other: forge(p, "seed", 7),
    "a column no run has": lambda p, other: forge(p, "extra", 1.0),
    "a summary column dropped": lambda p, other: pq.write_table(pq.read_table(p).drop_columns(["max_bus_rate"]), p),
    "cut short": lambda p, other: p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2]),
    "a FIFO": lambda p, other: (p.unlink(), os.mkfifo(p)),
    "a directory": lambda p, other: (p.unlink(), p.mkdir()),
    "two rows": lambda p, other: pq.write_table(pa.concat_tables([pq.read_table(p)] * 2), p),
    "status not one of a run's": lambda p, other: forge(p, "status", "done"),
}


@settings(max_examples=20, deadline=None)
@given(damage=st.sampled_from(sorted(DAMAGES)), victim=st.integers(0, len(SPECS) - 1),
       which=st.sampled_from(["summary", "series"]))
def test_a_damaged_per_run_file_is_moved_aside_and_only_its_run_is_redone(store, tmp_path_factory, damage, victim,
                                                                          which):
    out = copy_of(store, tmp_path_factory)
    spec, other = SPECS[victim], SPECS[(victim + 1) % len(SPECS)]
    path_of = summary_path if which == "summary" else series_path
    if which == "series" and damage in ("a summary column dropped", "another seed", "status not one of a run's"):
        damage = "another run's file copied over it"  # summary-only damages: the series has no such columns
    DAMAGES[damage](path_of(out / "runs", spec), path_of(out / "runs", other))
    assert record_problem(out / "runs", spec) is not None
    assert [run_state(out / "runs", s) for s in SPECS] == ["damaged" if s is spec else "completed" for s in SPECS]
    moved = set_aside(out / "runs", spec)
    assert moved and all(p.parent == out / "damaged" for p in moved)  # kept, not deleted
    assert run_state(out / "runs", spec) == "missing"  # to be redone
    write_record(out / "runs", spec, execute_run(spec))
    summary, _ = consolidate(SPECS, out)
    rows = pq.read_table(summary).to_pylist()
    assert [(r["run"], r["seed"]) for r in rows] == [(s.index, s.seed) for s in SPECS]  # none lost, none twice


@settings(max_examples=10, deadline=None)
@given(entry=st.sampled_from(sorted(LAYOUT)), kind=st.sampled_from(["file", "directory", "fifo"]))
def test_a_store_entry_of_the_wrong_kind_is_refused_naming_it(tmp_path_factory, entry, kind):
    out = tmp_path_factory.mktemp("layout")
    path = out / entry
    {"file": lambda: path.write_text("x"), "directory": path.mkdir, "fifo": lambda: os.mkfifo(path)}[kind]()
    fine = (kind == "directory") == LAYOUT[entry] and kind != "fifo"
    if fine:
        assert check_layout(out) == out
    else:
        with pytest.raises(ValueError, match=f"{entry} is .*; move it away, or give another --out"):
            check_layout(out)


@settings(max_examples=12, deadline=None)
@given(drop=st.sampled_from(["scenario", "run", "status", "param_error_norm", "axis_error_deg_1", "wall_s",
                             "max_bus_rate"]), empty=st.booleans())
def test_report_refuses_a_summary_it_cannot_use_in_one_line(store, tmp_path_factory, drop, empty):
    out = copy_of(store, tmp_path_factory)
    t = pq.read_table(out / "summary.parquet")
    pq.write_table(t.slice(0, 0) if empty else t.drop_columns([drop]), out / "summary.parquet")
    with pytest.raises(ValueError, match="holds no runs" if empty else f"has no column '{drop}'"):
        load_results(out)


def test_sigterm_while_dask_starts_exits_130_and_the_campaign_resumes(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('name = "t"\nscenarios = ["paper-fig18"]\nruns = 2\nseed = 1\nduration = 2\nplant = "analytic"\n'
                    'series_interval = 1\n')
    args = [sys.executable, "-m", "testbed", "campaign", str(path), "--out", str(tmp_path / "s"), "--workers", "1",
            "--quiet"]
    for delay in (1.0, 2.5):  # in the imports; while the cluster starts
        proc = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(delay)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode in (130, 0) and "Traceback" not in err, err  # 0: it had finished (a slow signal)
    done = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr
    assert pq.read_table(tmp_path / "s" / "summary.parquet").num_rows == 2
