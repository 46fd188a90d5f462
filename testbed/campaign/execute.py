"""Campaign runs: the plain-data spec a worker receives, one run on a worker, the campaign on a client."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from testbed.campaign.draws import Draws, dispersed_scenario, draw
from testbed.campaign.spec import Campaign, series_stride
from testbed.campaign.store import (STATUSES, campaign_lock, clean_runs_dir, consolidate, run_state, set_aside,
                                   write_record)
from testbed.config import Scenario
from testbed.signals import interrupts_held
from testbed.run import RunSeries, run

@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign: everything a worker needs, as picklable plain data.

    ``scenario`` is the undispersed scenario; :func:`dispersed_scenario` applies ``draws``
    on the worker, so a draw that makes an invalid configuration fails that run only.
    """

    scenario: Scenario
    index: int
    seed: int
    plant: str
    series_stride: int
    draws: Draws

    @property
    def config_hash(self) -> str:
        """SHA-256 (hex) of everything in the configuration that determines the run's result
        (not the testbed's code: after changing it, start a new campaign directory)."""
        text = json.dumps(_plain(self), sort_keys=True, allow_nan=True)
        return hashlib.sha256(text.encode()).hexdigest()

    @property
    def key(self) -> str:
        """File-name-safe identity: scenario, run index and configuration hash."""
        return f"{re.sub(r'[^A-Za-z0-9_.-]', '_', self.scenario.name)}-{self.index:04d}-{self.config_hash[:12]}"


def _plain(value):
    """JSON-ready copy of nested dataclasses, without the fields that do not take part in equality."""
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value) if f.compare}
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    return value


def run_specs(campaign: Campaign) -> list[RunSpec]:
    """All runs, interleaved (run 0 of every scenario, then run 1, ...) so that a partial
    campaign covers the scenarios evenly and long and short runs mix on the workers."""
    specs = []
    for index in range(campaign.runs):
        for scn, dispersions in zip(campaign.scenarios, campaign.dispersions_per_scenario()):
            seed, draws = draw(campaign, scn, index, dispersions)
            stride = series_stride(campaign.series_interval, scn)
            specs.append(RunSpec(scn, index, seed, campaign.plant, stride, draws))
    return specs


def _flatten(summary: dict) -> dict:
    """Run-summary values as table columns: lists become ``name_1..name_n``, a section (dict)
    ``name_key``."""
    out = {}
    for k, v in summary.items():
        if isinstance(v, dict):
            out |= {f"{k}_{key}": x for key, x in v.items()}
        elif isinstance(v, list):
            out |= {f"{k}_{i + 1}": x for i, x in enumerate(v)}
        else:
            out[k] = v
    return out


def _downsampled_series(spec: RunSpec, series: RunSeries) -> dict:
    """Every ``series_stride``-th sample and the last one, as table columns."""
    t = series.t
    idx = np.unique(np.r_[np.arange(0, len(t), spec.series_stride), len(t) - 1])
    # |n| applied from each sample on; none after the last.
    excitation = np.r_[np.linalg.norm(series.n, axis=1), np.nan]
    cols = {"scenario": [spec.scenario.name] * len(idx), "run": np.full(len(idx), spec.index), "t": t[idx],
            "param_error_norm": np.linalg.norm(series.theta_error[idx], axis=1)}
    cols |= {f"axis_error_deg_{i + 1}": column for i, column in enumerate(series.axis_error_deg[idx].T)}
    return cols | {"excitation_norm": excitation[idx],
                   "momentum_error_norm": np.linalg.norm(series.h_error[idx], axis=1),
                   "trace_P": series.trace_P[idx], "max_sigma": series.max_sigma[idx]}


def _record(spec: RunSpec, status: str, error: str | None, wall_s: float,
            summary: dict | None = None, series: dict | None = None) -> dict:
    """A summary-table row and series columns; the run's own scenario, seed and status are
    already in the row's first columns."""
    row = {"scenario": spec.scenario.name, "run": spec.index, "seed": spec.seed, "config_hash": spec.config_hash,
           "status": status, "error": error, **spec.draws.columns()}
    if summary is not None:
        row |= _flatten({k: v for k, v in summary.items() if k not in ("scenario", "seed", "status", "wall_s")})
    row["wall_s"] = wall_s
    return {"summary": row, "series": series}


def execute_run(spec: RunSpec) -> dict:
    """Run ``spec`` (on a worker) and return ``{"summary": row, "series": columns or None}``.

    Never raises: any failure, from an invalid dispersed configuration to an unstable
    plant, is the run's result (status 'failed', the error text), not the campaign's.
    """
    wall0 = time.perf_counter()
    try:
        result = run(dispersed_scenario(spec).replace(plant=spec.plant))
    except Exception as e:  # noqa: BLE001 - every failure of one run is recorded, the campaign goes on
        return _record(spec, "failed", f"{type(e).__name__}: {e}", time.perf_counter() - wall0)
    s = result.summary.to_dict()
    status, error = ("completed", None) if s["status"] == "completed" else ("failed", s["status"])
    return _record(spec, status, error, time.perf_counter() - wall0, s, _downsampled_series(spec, result.series))




@dataclass(frozen=True)
class CampaignOutcome:
    """Counts of one invocation (``skipped``: completed by an earlier one), the runs re-run
    because their files were damaged (their keys), and the tables written."""

    total: int
    skipped: int
    completed: int
    failed: int
    summary_path: Path | None
    series_path: Path | None
    damaged: tuple[str, ...] = ()


def run_campaign(campaign: Campaign, out_dir: str | Path, client,
                 progress: Callable[[int, int, dict], None] | None = None) -> CampaignOutcome:
    """Run the campaign's outstanding runs on a ``distributed.Client`` and write the results.

    Each finished run is written to ``out_dir/runs`` at once (by this process: workers need
    no shared file system); the consolidated tables are written at the end, also when the
    campaign is interrupted. A run whose files exist but do not read back is re-run
    (``CampaignOutcome.damaged``). ``progress(done, outstanding, summary_row)`` is called per
    finished run. The directory is locked for the call (:func:`campaign_lock`): a second
    campaign on it raises :class:`~testbed.campaign.store.CampaignBusyError`.
    """
    with campaign_lock(out_dir):
        return _run_locked(campaign, Path(out_dir), client, progress)


def _run_locked(campaign: Campaign, out_dir: Path, client, progress) -> CampaignOutcome:
    from distributed import as_completed

    runs_dir = out_dir / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    clean_runs_dir(runs_dir)
    specs = run_specs(campaign)
    states = [run_state(runs_dir, s) for s in specs]
    todo = [s for s, state in zip(specs, states) if state != "completed"]
    damaged = tuple(s.key for s, state in zip(specs, states) if state == "damaged")
    for s, state in zip(specs, states):
        if state == "damaged":  # kept for whoever wants to know what happened; the run is redone
            set_aside(runs_dir, s)
    futures = {client.submit(execute_run, s, pure=False): s for s in todo}
    counts = dict.fromkeys(STATUSES, 0)
    try:
        for done, future in enumerate(as_completed(list(futures)), 1):
            spec = futures.pop(future)
            try:
                record = future.result()
            except Exception as e:  # noqa: BLE001 - a lost worker or an unreadable result fails this run only
                record = _record(spec, "failed", f"{type(e).__name__}: {e}", math.nan)
            write_record(runs_dir, spec, record)
            counts[record["summary"]["status"]] += 1
            if progress is not None:
                progress(done, len(todo), record["summary"])
    finally:
        client.cancel(list(futures))  # outstanding only when interrupted
        with interrupts_held():  # a second Ctrl-C waits for the tables
            summary_path, series_path = consolidate(specs, out_dir)
    return CampaignOutcome(len(specs), len(specs) - len(todo), counts["completed"], counts["failed"],
                           summary_path, series_path, damaged)
