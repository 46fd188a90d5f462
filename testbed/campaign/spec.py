"""Monte Carlo campaigns: many dispersed runs of one or more scenarios, on Dask.

A campaign file is TOML (``examples/campaign_paper_methods.toml``)::

    name = "paper-methods"        # default: the file name without .toml
    scenarios = ["paper-case2", "paper-case3", "paper-fig18"]
    runs = 100                    # runs per scenario
    seed = 2015                   # campaign seed
    duration = 5000               # [s] for every scenario (default: each scenario's own)
    plant = "mujoco"              # or "analytic"
    series_interval = 10          # [s] between stored time-series samples

    [dispersions]
    axis_misalignment_deg = 0.5   # 1-sigma tilt of each true spin axis [deg]
    estimate_error_deg = 1.0      # 1-sigma tilt of each axis of theta_hat(0) [deg]
    initial_estimate = "base"     # tilt the scenario's theta_hat(0), or "truth": the run's true axes
    noise_scale_sigma = 0.2       # relative 1-sigma of the gyro and wheel-rate noise levels
    inertia_scale_sigma = 0.05    # relative 1-sigma of the principal moments of J

``scenarios`` lists registered scenarios (``testbed list``) or scenario files (names ending
in ``.toml``, relative to the campaign file; see :mod:`testbed.config.files`); their names
must differ. Only ``scenarios``, ``runs`` and ``seed`` are required; every dispersion
defaults to 0 (none). The seeds inside scenario files are not used: each run's seeds come
from the campaign seed.

Dispersions, drawn independently for every run:

* a **tilt** moves a unit axis ``a`` to ``cos|phi| a + sin|phi| phi/|phi|``, with ``phi``
  normal to ``a`` and Gaussian with ``sigma`` per transverse direction, so the tilt angle
  ``|phi|`` is Rayleigh distributed (mean 1.25 sigma). ``axis_misalignment_deg`` tilts the
  true axes (the paper's theta) away from the scenario's; ``estimate_error_deg`` tilts the
  initial estimate's axes away from the scenario's ``theta0`` (``initial_estimate =
  "base"``) or away from the run's own true axes (``"truth"``: the initial error is then
  exactly the dispersion);
* a **scale** is a log-normal factor ``exp(sigma z)``, median 1: one for the gyro and one
  for the wheel-rate noise level, and one per principal axis of J
  (``J' = S J S``, ``S = diag(sqrt(f_x), sqrt(f_y), sqrt(f_z))``). The estimator's R and
  the measurement's J follow the dispersed values: the filter knows the noise levels and
  the inertia, as the paper assumes.

Seeds: run ``i`` draws from ``numpy.random.SeedSequence(seed).spawn(runs)[i]``, whose four
children feed the sensor noise, the true-axis tilts, the estimate tilts and the scales.
Every scenario's run ``i`` therefore sees the same draws (common random numbers: the
scenarios are compared on equal terms), and nothing depends on the worker count or the
order in which runs finish.

Results, in the campaign directory: ``runs/<key>.summary.parquet`` and
``runs/<key>.series.parquet`` as each run finishes (``key`` = scenario, run index and a
hash of the run's full configuration, seed included), then ``summary.parquet`` (one row
per run: scenario, run, seed, config_hash, status, error, the dispersion draws, the
``testbed run --json`` keys with lists flattened to ``name_1..name_n``, wall_s) and
``series.parquet`` (long format: scenario, run, t, param_error_norm,
axis_error_deg_1..n, excitation_norm, momentum_error_norm, trace_P, max_sigma). Running
the same campaign again skips the runs that completed and retries the rest (the hash covers
the configuration, not the testbed's code: after changing the code, use a new directory).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from testbed.geometry import unit_axes
from testbed.run.loop import run
from testbed.config.files import ScenarioFileError, check_keys, read_toml, scenario_from_toml, validated
from testbed.config import Scenario, get_scenario
from testbed.config.scenario import PLANTS
from testbed.config.validation import require_choice, require_integer, require_number

TOP_LEVEL = ("name", "scenarios", "runs", "seed", "duration", "plant", "series_interval", "dispersions")
INITIAL_ESTIMATES = ("base", "truth")
# Children of each run's SeedSequence, by purpose (the order is part of the results).
NOISE, TRUE_AXES, ESTIMATE, SCALES = range(4)
STATUSES = ("completed", "failed")


@dataclass(frozen=True)
class Dispersions:
    """How the runs of a campaign differ (all 0: only the sensor noise seed differs).

    axis_misalignment_deg : 1-sigma tilt [deg] of each true spin axis, per transverse direction
    estimate_error_deg : 1-sigma tilt [deg] of each axis of the initial estimate theta_hat(0)
    initial_estimate : what ``estimate_error_deg`` tilts: 'base' (the scenario's theta0) or
        'truth' (the run's dispersed true axes)
    noise_scale_sigma : log-sigma [-] of the factors on sigma_gyro and sigma_wheel
    inertia_scale_sigma : log-sigma [-] of the factors on the principal moments of J
    """

    axis_misalignment_deg: float = 0.0
    estimate_error_deg: float = 0.0
    initial_estimate: str = "base"
    noise_scale_sigma: float = 0.0
    inertia_scale_sigma: float = 0.0

    def __post_init__(self) -> None:
        for f in ("axis_misalignment_deg", "estimate_error_deg", "noise_scale_sigma", "inertia_scale_sigma"):
            value = getattr(self, f)
            if require_number(value, f"dispersions.{f}", positive=False) < 0:
                raise ValueError(f"dispersions.{f} must be >= 0, got {value!r}")
        require_choice(self.initial_estimate, "dispersions.initial_estimate", INITIAL_ESTIMATES)


@dataclass(frozen=True)
class Campaign:
    """Scenarios run ``runs`` times each with dispersions drawn from ``seed``.

    The scenarios carry the campaign's duration already; ``series_interval`` [s] must be a
    whole number of every scenario's control_dt.
    """

    name: str
    scenarios: tuple[Scenario, ...]
    runs: int
    seed: int
    plant: str = "mujoco"
    series_interval: float = 10.0
    dispersions: Dispersions = Dispersions()

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise ValueError(f"name must be a non-empty string, got {self.name!r}")
        if not self.scenarios or not all(isinstance(s, Scenario) for s in self.scenarios):
            raise ValueError("scenarios must list at least one scenario")
        names = [s.name for s in self.scenarios]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ValueError(f"scenarios: {', '.join(repeated)} listed twice; give each scenario its own name")
        require_integer(self.runs, "runs", 1)
        require_integer(self.seed, "seed", 0)
        require_choice(self.plant, "plant", PLANTS)
        require_number(self.series_interval, "series_interval")
        for s in self.scenarios:
            _series_stride(self.series_interval, s)

    def replace(self, **changes) -> "Campaign":
        return dataclasses.replace(self, **changes)


def _series_stride(interval: float, scn: Scenario) -> int:
    """Control steps between stored series samples; refuse an interval off the step grid."""
    stride = round(interval / scn.control_dt)
    if stride < 1 or abs(stride * scn.control_dt - interval) > 1e-9 * interval:
        raise ValueError(f"series_interval = {interval} s must be a whole number of {scn.name}'s "
                         f"control_dt = {scn.control_dt} s")
    return stride


def _load_scenario(entry, folder: Path, where: str) -> Scenario:
    if not isinstance(entry, str):
        raise ScenarioFileError(f"{where}: entries must be scenario names or .toml paths, got {entry!r}")
    if entry.endswith(".toml"):
        return scenario_from_toml(folder / entry)
    return validated(where, lambda: get_scenario(entry))


def campaign_from_toml(path: str | Path) -> Campaign:
    """Read and validate a campaign file (format in the module docstring).

    Raises
    ------
    ScenarioFileError
        (a ValueError) naming the file, the field and what to change.
    """
    path = Path(path)
    doc = read_toml(path, "campaign")
    check_keys(doc, TOP_LEVEL, str(path))
    for required in ("scenarios", "runs", "seed"):
        if required not in doc:
            raise ScenarioFileError(f"{path}: missing {required!r} "
                                    "(the format is in the README and in testbed/campaign.py)")
    entries = doc["scenarios"]
    if not isinstance(entries, list):
        entries = [entries]
    scenarios = [_load_scenario(e, path.parent, f"{path} scenarios") for e in entries]
    if "duration" in doc:
        scenarios = [validated(f"{path} duration", lambda s=s: s.replace(duration=doc["duration"])) for s in scenarios]
    table = doc.get("dispersions", {})
    if not isinstance(table, dict):
        raise ScenarioFileError(f"{path}: dispersions must be a table ([dispersions]), got {table!r}")
    fields = tuple(f.name for f in dataclasses.fields(Dispersions))
    check_keys(table, fields, f"{path} [dispersions]")
    dispersions = validated(f"{path} [dispersions]", lambda: Dispersions(**table))
    top = {k: doc[k] for k in ("runs", "seed", "plant", "series_interval") if k in doc}
    return validated(str(path), lambda: Campaign(name=doc.get("name", path.stem), scenarios=tuple(scenarios),
                                                  dispersions=dispersions, **top))


# Draws ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Draws:
    """One run's dispersed values.

    true_axes, theta0 : (n, 3) unit spin axes of the truth and of theta_hat(0)
    misalignment_deg, estimate_error_deg : (n,) their tilt angles [deg]
    noise_scale : (gyro, wheel) factors [-]
    inertia_scale : (x, y, z) factors on the principal moments of J [-]
    """

    true_axes: tuple
    misalignment_deg: tuple
    theta0: tuple
    estimate_error_deg: tuple
    noise_scale: tuple
    inertia_scale: tuple

    def columns(self) -> dict:
        """Summary-table columns of the draws (the axes themselves are in the series' t = 0)."""
        cols = {f"misalignment_deg_{i + 1}": a for i, a in enumerate(self.misalignment_deg)}
        cols |= {f"estimate_error_deg_{i + 1}": a for i, a in enumerate(self.estimate_error_deg)}
        cols |= {"noise_scale_gyro": self.noise_scale[0], "noise_scale_wheel": self.noise_scale[1]}
        return cols | {f"inertia_scale_{c}": f for c, f in zip("xyz", self.inertia_scale)}


def _stream(campaign_seed: int, index: int, purpose: int) -> np.random.SeedSequence:
    """``SeedSequence(campaign_seed).spawn(...)[index].spawn(...)[purpose]``, without the spawn state."""
    return np.random.SeedSequence(campaign_seed, spawn_key=(index, purpose))


def tilt_axes(axes: np.ndarray, sigma_deg: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Tilt each unit axis (rows of ``axes``, (n, 3)) by a Gaussian normal vector of 1-sigma ``sigma_deg``.

    Returns the tilted unit axes (n, 3) and the tilt angles (n,) [deg]. The normal draws are
    taken whatever ``sigma_deg`` is, so later draws do not depend on it.
    """
    axes = unit_axes(np.asarray(axes, dtype=float).T).T
    z = rng.standard_normal((len(axes), 2))
    # Transverse basis (u, v) of each axis, from the coordinate axis least aligned with it.
    ref = np.eye(3)[np.argmin(np.abs(axes), axis=1)]
    u = np.cross(axes, ref)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(axes, u)
    phi = np.radians(sigma_deg) * (z[:, :1] * u + z[:, 1:] * v)
    angle = np.linalg.norm(phi, axis=1)
    tilted = np.cos(angle)[:, None] * axes + np.sinc(angle / np.pi)[:, None] * phi  # sin|phi| phi/|phi|
    return tilted, np.degrees(angle)


def draw(campaign: Campaign, scn: Scenario, index: int) -> tuple[int, Draws]:
    """The sensor noise seed and the dispersions of run ``index`` of ``scn``."""
    d = campaign.dispersions
    noise_seed = int(_stream(campaign.seed, index, NOISE).generate_state(1, np.uint64)[0]) >> 1  # fits int64
    true_axes, misalignment = tilt_axes(scn.spacecraft.spin_axes_B, d.axis_misalignment_deg,
                                        np.random.default_rng(_stream(campaign.seed, index, TRUE_AXES)))
    reference = scn.estimator.theta0 if d.initial_estimate == "base" else true_axes
    theta0, estimate_error = tilt_axes(reference, d.estimate_error_deg,
                                       np.random.default_rng(_stream(campaign.seed, index, ESTIMATE)))
    rng = np.random.default_rng(_stream(campaign.seed, index, SCALES))
    noise_scale = np.exp(d.noise_scale_sigma * rng.standard_normal(2))
    inertia_scale = np.exp(d.inertia_scale_sigma * rng.standard_normal(3))
    return noise_seed, Draws(_tuples(true_axes), tuple(misalignment.tolist()), _tuples(theta0),
                             tuple(estimate_error.tolist()), tuple(noise_scale.tolist()),
                             tuple(inertia_scale.tolist()))


def _tuples(a: np.ndarray) -> tuple:
    return tuple(tuple(row) for row in a.tolist())


# Runs -------------------------------------------------------------------------------------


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


def plan(campaign: Campaign) -> list[RunSpec]:
    """All runs, interleaved (run 0 of every scenario, then run 1, ...) so that a partial
    campaign covers the scenarios evenly and long and short runs mix on the workers."""
    specs = []
    for index in range(campaign.runs):
        for scn in campaign.scenarios:
            seed, draws = draw(campaign, scn, index)
            stride = _series_stride(campaign.series_interval, scn)
            specs.append(RunSpec(scn, index, seed, campaign.plant, stride, draws))
    return specs


def dispersed_scenario(spec: RunSpec) -> Scenario:
    """The scenario of ``spec`` with its draws applied (validated by the config dataclasses)."""
    scn, d = spec.scenario, spec.draws
    S = np.diag(np.sqrt(d.inertia_scale))
    spacecraft = dataclasses.replace(scn.spacecraft, spin_axes_B=d.true_axes,
                                     J_B=_tuples(S @ scn.spacecraft.J_B_array @ S))
    gyro, wheel = d.noise_scale
    sensors = dataclasses.replace(scn.sensors, sigma_gyro=scn.sensors.sigma_gyro * gyro,
                                  sigma_wheel=scn.sensors.sigma_wheel * wheel)
    estimator = dataclasses.replace(scn.estimator, theta0=d.theta0)
    return scn.replace(spacecraft=spacecraft, sensors=sensors, estimator=estimator, seed=spec.seed)


def _flatten(summary: dict) -> dict:
    """Run-summary values as table columns: lists become ``name_1..name_n``."""
    out = {}
    for k, v in summary.items():
        if isinstance(v, list):
            out |= {f"{k}_{i + 1}": x for i, x in enumerate(v)}
        else:
            out[k] = v
    return out


def _downsampled_series(spec: RunSpec, series: dict) -> dict:
    """Every ``series_stride``-th sample and the last one, as table columns."""
    t = series["t"]
    idx = np.unique(np.r_[np.arange(0, len(t), spec.series_stride), len(t) - 1])
    # |n| applied from each sample on; none after the last.
    excitation = np.r_[np.linalg.norm(series["n"], axis=1), np.nan]
    cols = {"scenario": [spec.scenario.name] * len(idx), "run": np.full(len(idx), spec.index), "t": t[idx],
            "param_error_norm": np.linalg.norm(series["theta_error"][idx], axis=1)}
    cols |= {f"axis_error_deg_{i + 1}": column for i, column in enumerate(series["axis_error_deg"][idx].T)}
    return cols | {"excitation_norm": excitation[idx],
                   "momentum_error_norm": np.linalg.norm(series["h_error"][idx], axis=1),
                   "trace_P": series["trace_P"][idx], "max_sigma": series["max_sigma"][idx]}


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
        result = run(dispersed_scenario(spec), spec.plant)
    except Exception as e:  # noqa: BLE001 - every failure of one run is recorded, the campaign goes on
        return _record(spec, "failed", f"{type(e).__name__}: {e}", time.perf_counter() - wall0)
    s = result.summary
    status, error = ("completed", None) if s["status"] == "completed" else ("failed", s["status"])
    return _record(spec, status, error, time.perf_counter() - wall0, s, _downsampled_series(spec, result.series))


# Files ------------------------------------------------------------------------------------


def _write_atomic(table: pa.Table, path: Path) -> None:
    """Write Parquet so that a file that exists is whole, even if the process dies mid-write."""
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def _summary_path(runs_dir: Path, spec: RunSpec) -> Path:
    return runs_dir / f"{spec.key}.summary.parquet"


def _series_path(runs_dir: Path, spec: RunSpec) -> Path:
    return runs_dir / f"{spec.key}.series.parquet"


def _write_record(runs_dir: Path, spec: RunSpec, record: dict) -> None:
    # The summary goes last: its presence says the run's files are complete.
    if record["series"] is not None:
        _write_atomic(pa.table(record["series"]), _series_path(runs_dir, spec))
    summary = pa.Table.from_pylist([record["summary"]])
    # Text even when empty, so that every run's file agrees on the column's type.
    summary = summary.set_column(summary.schema.get_field_index("error"), "error", summary["error"].cast(pa.string()))
    _write_atomic(summary, _summary_path(runs_dir, spec))


def _completed(runs_dir: Path, spec: RunSpec) -> bool:
    path = _summary_path(runs_dir, spec)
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
    for name, path_of in (("summary", _summary_path), ("series", _series_path)):
        table = _concat([p for p in (path_of(runs_dir, s) for s in specs) if p.is_file()])
        if table is None:
            written.append(None)
            continue
        _write_atomic(table, out_dir / f"{name}.parquet")
        written.append(out_dir / f"{name}.parquet")
    return written[0], written[1]


@dataclass(frozen=True)
class CampaignOutcome:
    """Counts of one invocation (``skipped``: completed by an earlier one) and the tables written."""

    total: int
    skipped: int
    completed: int
    failed: int
    summary_path: Path | None
    series_path: Path | None


def run_campaign(campaign: Campaign, out_dir: str | Path, client,
                 progress: Callable[[int, int, dict], None] | None = None) -> CampaignOutcome:
    """Run the campaign's outstanding runs on a ``distributed.Client`` and write the results.

    Each finished run is written to ``out_dir/runs`` at once (by this process: workers need
    no shared file system); the consolidated tables are written at the end, also when the
    campaign is interrupted. ``progress(done, outstanding, summary_row)`` is called per
    finished run.
    """
    from distributed import as_completed

    out_dir = Path(out_dir)
    runs_dir = out_dir / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    specs = plan(campaign)
    todo = [s for s in specs if not _completed(runs_dir, s)]
    futures = {client.submit(execute_run, s, pure=False): s for s in todo}
    counts = dict.fromkeys(STATUSES, 0)
    try:
        for done, future in enumerate(as_completed(list(futures)), 1):
            spec = futures.pop(future)
            try:
                record = future.result()
            except Exception as e:  # noqa: BLE001 - a lost worker or an unreadable result fails this run only
                record = _record(spec, "failed", f"{type(e).__name__}: {e}", math.nan)
            _write_record(runs_dir, spec, record)
            counts[record["summary"]["status"]] += 1
            if progress is not None:
                progress(done, len(todo), record["summary"])
    finally:
        client.cancel(list(futures))  # outstanding only when interrupted
        summary_path, series_path = consolidate(specs, out_dir)
    return CampaignOutcome(len(specs), len(specs) - len(todo), counts["completed"], counts["failed"],
                           summary_path, series_path)


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None,
                dashboard: bool = True) -> Iterator:
    """A ``distributed.Client``: on the scheduler at ``scheduler`` (e.g. ``tcp://host:8786``),
    or on a local cluster of ``workers`` (default: one per core) single-threaded processes.

    The local cluster listens on 127.0.0.1 only, its dashboard (``dashboard=True``) on
    127.0.0.1:8787 or, when that is taken, another free port (with a warning).
    """
    from dask.system import CPU_COUNT
    from distributed import Client, LocalCluster

    if scheduler is not None:
        if workers is not None:
            raise ValueError("--workers sizes a local cluster; with --scheduler, start as many workers as "
                             "wanted where the cluster runs")
        with Client(scheduler) as client:
            yield client
        return
    if workers is not None:
        require_integer(workers, "--workers", 1)
    # Small linear algebra: BLAS threads only cost (see testbed/__init__.py); the testbed's value wins.
    env = {"OPENBLAS_NUM_THREADS": os.environ["OPENBLAS_NUM_THREADS"]}
    # Without the dashboard the scheduler still serves health checks over HTTP: on a free port.
    with LocalCluster(n_workers=workers or CPU_COUNT, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:8787" if dashboard else "127.0.0.1:0",
                      scheduler_kwargs={"dashboard": dashboard}, env=env) as cluster, Client(cluster) as client:
        yield client
