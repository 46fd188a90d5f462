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
from testbed.analysis.figures import figure_bytes
from testbed.inputs import regular_file
from testbed.outputs import AtomicFiles, check_output_dir, check_output_file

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


def _read_table(path: Path, what: str) -> pa.Table:
    regular_file(path, what)
    try:
        return pq.read_table(path)
    except (pa.ArrowException, OSError) as e:
        raise ValueError(f"{path} is not a readable Parquet table ({' '.join(str(e).split())[:120]}); run "
                         "`testbed campaign` on its campaign file again to rewrite it") from None


def _require_columns(table: pa.Table, path: Path, columns: dict) -> None:
    """``columns``: name -> (type test, type in words); a missing or mistyped column is refused."""
    for name, (test, words) in columns.items():
        if name not in table.column_names:
            raise ValueError(f"{path} has no column {name!r}; it was not written by `testbed campaign` (run the "
                             "campaign again to rewrite it)")
        kind = table.schema.field(name).type
        if not (test(kind) or pa.types.is_null(kind)):
            raise ValueError(f"{path}: column {name!r} holds {kind}, not {words}; it was not written by "
                             "`testbed campaign` (run the campaign again to rewrite it)")


def _numeric(kind) -> bool:
    return pa.types.is_floating(kind) or pa.types.is_integer(kind)


def _text(kind) -> bool:
    return pa.types.is_string(kind) or pa.types.is_large_string(kind)


KEY_COLUMNS = {"scenario": (_text, "text"), "run": (pa.types.is_integer, "integers"), "status": (_text, "text")}
SERIES_COLUMNS = {"scenario": (_text, "text"), "run": (pa.types.is_integer, "integers"), "t": (_numeric, "numbers"),
                  "param_error_norm": (_numeric, "numbers")}


def load_results(campaign_dir: str | Path) -> tuple[pa.Table, pa.Table | None]:
    """The summary table and the series table (None when no run produced a series), checked:
    the columns the report reads are there with their types, and there is at least one run.

    Raises
    ------
    FileNotFoundError
        No ``summary.parquet`` (the campaign has not run).
    ValueError
        A table that does not read, lacks a column or has none of the runs.
    """
    campaign_dir = Path(campaign_dir)
    summary_file = campaign_dir / "summary.parquet"
    if not summary_file.exists() and not summary_file.is_symlink():
        raise FileNotFoundError(f"{campaign_dir} has no summary.parquet: run `testbed campaign` on its campaign file "
                                "first (a campaign that was stopped resumes)")
    summary = _read_table(summary_file, "campaign summary")
    _require_columns(summary, summary_file, KEY_COLUMNS)
    if summary.num_rows == 0:
        raise ValueError(f"{summary_file} holds no runs; run `testbed campaign` on its campaign file first")
    if _completed_mask(summary).any():
        metrics = {m: (_numeric, "numbers") for m in METRICS if m != "axis_error_deg_max"}
        _require_columns(summary, summary_file, {"axis_error_deg_1": (_numeric, "numbers"), **metrics})
    series_file = campaign_dir / "series.parquet"
    if not series_file.exists():
        return summary, None
    series = _read_table(series_file, "campaign series")
    _require_columns(series, series_file, SERIES_COLUMNS)
    return summary, series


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


def fan_chart(summary: pa.Table, series: pa.Table) -> Figure:
    """The parameter error over time: median and percentile bands of every scenario's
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
    return fig


def write_report(campaign_dir: str | Path, out_dir: str | Path | None = None,
                 force: bool = False) -> tuple[str, list[Path]]:
    """The Markdown table, and the files written into ``out_dir`` (default: the campaign
    directory): ``report.md`` and, when there are series, ``param_error_fan.png``, claimed
    together (:class:`testbed.outputs.AtomicFiles`: an existing report is replaced only with
    ``force``)."""
    summary, series = load_results(campaign_dir)
    out_dir = check_output_dir(out_dir if out_dir is not None else campaign_dir)
    table = format_table(scenario_statistics(summary))
    with AtomicFiles(replace=force) as files:
        files.stage(check_output_file(out_dir / "report.md", ".md"), (table + "\n").encode())
        if series is not None:
            fan = check_output_file(out_dir / "param_error_fan.png", ".png")
            files.stage(fan, figure_bytes(fan_chart(summary, series), "png", dpi=120))
        return table, files.commit()
