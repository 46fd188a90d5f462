"""Statistics of a campaign's results: a percentile table per scenario and a fan chart.

Reads the ``summary.parquet`` and ``series.parquet`` that :func:`testbed.campaign.spec.run_campaign`
writes; only runs with status 'completed' enter the statistics, the others are counted.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from matplotlib import colormaps
from matplotlib.figure import Figure  # no pyplot: no backend to choose, nothing global to change

from estimators.consistency import chi2_band
from testbed.analysis.figures import save_figure
from testbed.outputs import write_bytes_atomic

# summary column -> label (no '|': the labels go into Markdown tables);
# "axis_error_deg_max" is the worst of the axis_error_deg_i columns.
METRICS = {
    "param_error_norm": "final ‖θ̂ − θ‖ [-]",
    "axis_error_deg_max": "final worst axis error [deg]",
    "max_excitation_norm": "max ‖n‖ [rad/s²]",
    "max_bus_rate": "max ‖ω‖ [rad/s]",
    "momentum_error_norm": "final ‖ĥ − h‖ [N m s]",
    "wall_s": "wall time per run [s]",
}
PERCENTILES = (5, 50, 95)
FAN_BANDS = ((5, 95, 0.15), (25, 75, 0.3))  # (low, high percentile, fill opacity)


def load_results(campaign_dir: str | Path) -> tuple[pa.Table, pa.Table | None]:
    """The summary table and the series table (None when no run produced a series)."""
    campaign_dir = Path(campaign_dir)
    summary = campaign_dir / "summary.parquet"
    if not summary.is_file():
        raise FileNotFoundError(f"{campaign_dir} has no summary.parquet: run `testbed campaign` on its "
                                "campaign file first (a campaign that was stopped resumes)")
    series = campaign_dir / "series.parquet"
    return pq.read_table(summary), pq.read_table(series) if series.is_file() else None


def _scenarios(table: pa.Table) -> list[str]:
    """Scenario names in order of first appearance (the campaign file's order)."""
    return list(dict.fromkeys(table["scenario"].to_pylist()))


def _completed_mask(summary: pa.Table) -> np.ndarray:
    return np.array(summary["status"].to_pylist()) == "completed"


def _column(summary: pa.Table, name: str) -> np.ndarray:
    if name == "axis_error_deg_max":
        cols = [c for c in summary.column_names if c.startswith("axis_error_deg_")]
        return np.max([_column(summary, c) for c in cols], axis=0)
    return summary[name].to_numpy(zero_copy_only=False).astype(float)


def scenario_statistics(summary: pa.Table) -> dict[str, dict]:
    """Per scenario: ``runs``, ``completed`` and, per metric of :data:`METRICS`, the
    5th/50th/95th percentiles over completed runs (None when none completed)."""
    ok = _completed_mask(summary)
    names = np.array(summary["scenario"].to_pylist())
    stats = {}
    for scenario in _scenarios(summary):
        rows = ok & (names == scenario)
        entry = {"runs": int(np.sum(names == scenario)), "completed": int(rows.sum())}
        for metric in METRICS:
            entry[metric] = tuple(np.percentile(_column(summary, metric)[rows], PERCENTILES)) if rows.any() else None
        entry["nees"] = _mean_nees(summary, rows)
        stats[scenario] = entry
    return stats


def _mean_nees(summary: pa.Table, rows: np.ndarray) -> tuple[float, float, float] | None:
    """Mean final NEES of theta over the completed runs and the two-sided 95 % band a consistent
    estimator's mean falls in (chi-square with 3n degrees of freedom per run); None without a covariance."""
    if "theta_nees" not in summary.column_names or not rows.any():
        return None
    values = _column(summary, "theta_nees")[rows]
    if np.isnan(values).any():
        return None
    dof = sum(c.startswith("theta_hat_") for c in summary.column_names)
    low, high = chi2_band(dof, int(rows.sum()))
    return float(values.mean()), low, high


def format_table(stats: dict[str, dict]) -> str:
    """A Markdown table: a column per scenario, a row per metric, cells 'median [p5, p95]'."""
    names = list(stats)
    lines = ["| median [5th, 95th percentile] | " + " | ".join(names) + " |",
             "|---|" + "---|" * len(names),
             "| runs completed | " + " | ".join(f"{s['completed']}/{s['runs']}" for s in stats.values()) + " |"]
    for metric, label in METRICS.items():
        cells = ["-" if s[metric] is None else f"{s[metric][1]:.3g} [{s[metric][0]:.3g}, {s[metric][2]:.3g}]"
                 for s in stats.values()]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    cells = ["-" if s["nees"] is None else f"{s['nees'][0]:.3g} [{s['nees'][1]:.3g}, {s['nees'][2]:.3g}]"
             for s in stats.values()]
    lines.append("| mean final NEES of θ [95 % band of a consistent filter] | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def percentile_bands(t: np.ndarray, values: np.ndarray, percentiles) -> tuple[np.ndarray, np.ndarray]:
    """The sample times (m,) and the percentiles (len(percentiles), m) of ``values`` at each time."""
    times, at = np.unique(t, return_inverse=True)
    order = np.argsort(at, kind="stable")
    groups = np.split(values[order], np.cumsum(np.bincount(at))[:-1])
    return times, np.array([np.percentile(g, percentiles) for g in groups]).T


def write_fan_chart(summary: pa.Table, series: pa.Table, path: str | Path) -> Path:
    """PNG of the parameter error over time: median and percentile bands of every scenario's
    completed runs, on one set of (log) axes."""
    ok = _completed_mask(summary)
    done = set(zip(np.array(summary["scenario"].to_pylist())[ok], summary["run"].to_numpy()[ok]))
    names, runs = np.array(series["scenario"].to_pylist()), series["run"].to_numpy()
    keep = np.array([(s, r) in done for s, r in zip(names, runs)], dtype=bool)
    t, err = series["t"].to_numpy(), series["param_error_norm"].to_numpy()
    percentiles = sorted({p for lo, hi, _ in FAN_BANDS for p in (lo, hi)} | {50})
    fig = Figure(figsize=(8, 4.5))
    ax = fig.subplots()
    for color, scenario in zip(colormaps["tab10"].colors, _scenarios(summary)):
        rows = keep & (names == scenario)
        if not rows.any():
            continue
        times, bands = percentile_bands(t[rows], err[rows], percentiles)
        band = dict(zip(percentiles, bands))
        for lo, hi, alpha in FAN_BANDS:
            ax.fill_between(times, band[lo], band[hi], color=color, alpha=alpha, linewidth=0)
        ax.plot(times, band[50], color=color, label=f"{scenario} (median of {len(set(runs[rows]))})")
    ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$|\hat\theta - \theta|$ [-]")
    bands_text = ", ".join(f"{lo}-{hi}" for lo, hi, _ in FAN_BANDS)
    ax.set_title(f"Parameter error: median and {bands_text} percentile bands")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path, dpi=120)
    return path


def write_report(campaign_dir: str | Path, out_dir: str | Path | None = None) -> tuple[str, list[Path]]:
    """The Markdown table, and the files written into ``out_dir`` (default: the campaign
    directory): ``report.md`` and, when there are series, ``param_error_fan.png``."""
    summary, series = load_results(campaign_dir)
    out_dir = Path(out_dir if out_dir is not None else campaign_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    table = format_table(scenario_statistics(summary))
    report = out_dir / "report.md"
    write_bytes_atomic(report, (table + "\n").encode())
    paths = [report]
    if series is not None:
        paths.append(write_fan_chart(summary, series, out_dir / "param_error_fan.png"))
    return table, paths
