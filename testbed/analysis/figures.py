"""Figures from recordings: one run (laid out like the paper's Figs. 2-18, and more), several
runs overlaid, a comparison recording, a cross-check recording.

Every figure is drawn from recordings read back with :func:`testbed.recording.read_recording`,
so ``testbed run --figures`` (which reads its own recording back) and ``testbed figures
RUN.rrd`` are one code path and give identical files.

One run: one plot per quantity, a colour per wheel (the viewer's colours), x, y, z by line
style where a wheel has three components (the 12 lines of θ̂ − θ). Several runs: one panel
per component, a colour per run. Legends sit outside the plotted data, right of it; time is
in seconds; every axis carries its unit. Size :data:`FIG_SIZE_IN` at :data:`DPI`
(1600 × 900 px for a figure of up to two panel rows, taller with more rows).
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.figure import Figure  # no pyplot: no backend to choose, nothing global to change
from matplotlib.lines import Line2D
from matplotlib.ticker import ScalarFormatter

from testbed.analysis.payoff_figure import payoff_figure
from testbed.outputs import AtomicFiles
from testbed.recording.streams import PALETTE, XYZ_COLORS, index_colors, wheel_colors
from testbed.recording.write import COMPARED, compare_name, run_labels
from testbed.run.crosscheck import TARGETS

FIG_SIZE_IN = (8.0, 4.5)
ROW_HEIGHT_IN = 2.2  # per panel row beyond two
DPI = 200
FORMATS = ("png", "svg", "pdf")
COMPONENT_STYLES = ("-", "--", ":")  # x, y, z
# Dates and random ids left out, so that the same data give the same file.
SAVE_METADATA = {"png": {}, "svg": {"Date": None}, "pdf": {"CreationDate": None}}


@dataclass(frozen=True)
class Quantity:
    """A run entity as a figure: ``members`` says what its columns are ("xyz", "wheel" i,
    "axis" (wheel i, x y z), "index" of an ordered eigenvalue, or one "scalar")."""

    name: str
    entity: str
    title: str
    ylabel: str
    members: str
    symbol: str
    log: bool = False
    step: bool = False


QUANTITIES = (
    Quantity("bus_rate", "telemetry/omega_BN_B", "bus rate", r"$\omega_{BN}^B$ [rad/s]", "xyz", r"\omega"),
    Quantity("wheel_rates", "telemetry/nu", "wheel rates", r"$\nu$ [rad/s]", "wheel", r"\nu"),
    Quantity("param_error", "estimate/theta_error", "parameter error components",
             r"$\hat\theta - \theta$ [-]", "axis", r"\tilde a"),
    Quantity("param_error_norm", "estimate/theta_error_norm", "parameter error",
             r"$\|\hat\theta - \theta\|$ [-]", "scalar", r"\|\hat\theta - \theta\|"),
    Quantity("axis_error", "estimate/axis_error_deg", "axis errors", r"$\angle(\hat a_i, a_i)$ [deg]", "wheel", "a"),
    Quantity("momentum_error", "estimate/h_error", "momentum estimate error", r"$\hat h - h$ [N m s]", "xyz",
             r"\tilde h"),
    Quantity("excitation", "excitation/n", "null motion excitation", r"$n$ [rad/s$^2$]", "wheel", "n", step=True),
    Quantity("rho", "excitation/rho", "RH-NME excitation weight", r"$\rho$ [-]", "scalar", r"\rho", log=True,
             step=True),  # log: the paper's constant 1e-5 reads as 1e-5, not as 1 with an offset
    Quantity("trace_P", "estimate/trace_P", "covariance trace", r"trace $P$ [-]", "scalar", r"\mathrm{tr}\,P",
             log=True),
    Quantity("max_sigma", "estimate/max_sigma", "largest standard deviation of P", r"max 1$\sigma$ of $P$ [-]",
             "scalar", r"\sigma_\max", log=True),
    Quantity("pointing_error", "control/pointing_error_arcsec", "pointing error against the reference",
             "pointing error [arcsec]", "scalar", r"\phi"),
    Quantity("gram_eig", "estimate/gram_eig", "wheel-rate Gram eigenvalues (0: a direction never visited)",
             r"eig $\sum \nu\nu^T$ [rad$^2$/s$^2$]", "index", "g", log=True),
)

#: compare entity -> (y label, log scale)
COMPARE_AXES = {
    "param_error_norm": (r"$\|\hat\theta - \theta\|$ [-]", False),
    "max_axis_error_deg": ("worst axis error [deg]", False),
    "excitation_norm": (r"$\|n\|$ [rad/s$^2$]", False),
    "trace_P": (r"trace $P$ [-]", True),
    "h_error_norm": (r"$\|\hat h - h\|$ [N m s]", False),
}


def _rgb(color) -> tuple:
    return tuple(c / 255 for c in color)


def _members(q: Quantity, k: int) -> list[tuple[str, tuple, str]]:
    """(legend label, colour, line style) of each of the ``k`` columns of ``q`` for one run."""
    if q.members == "xyz":
        return [(rf"${q.symbol}_{c}$", _rgb(XYZ_COLORS[i]), "-") for i, c in enumerate("xyz")]
    if q.members == "axis":
        colors = wheel_colors(k // 3)
        return [(rf"${q.symbol}_{{{i + 1}{c}}}$", _rgb(colors[i]), COMPONENT_STYLES[j])
                for i in range(k // 3) for j, c in enumerate("xyz")]
    if q.members == "wheel":
        return [(rf"${q.symbol}_{i + 1}$", _rgb(c), "-") for i, c in enumerate(wheel_colors(k))]
    if q.members == "index":
        return [(rf"${q.symbol}_{i + 1}$", _rgb(c), "-") for i, c in enumerate(index_colors(k))]
    return [(rf"${q.symbol}$", _rgb(PALETTE[0]), "-")]


def _grid(k: int, members: str) -> tuple[int, int]:
    """Panel rows and columns for ``k`` panels: x, y, z side by side, four wheels 2 x 2."""
    cols = 3 if members in ("xyz", "axis") else 2 if k == 4 else min(k, 3)
    return math.ceil(k / cols), cols


def _figure(rows: int = 1, cols: int = 1) -> tuple[Figure, np.ndarray]:
    height = FIG_SIZE_IN[1] if rows <= 2 else ROW_HEIGHT_IN * rows
    fig = Figure(figsize=(FIG_SIZE_IN[0], height), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, sharex=True, squeeze=False).ravel())
    return fig, axes


def _finish(fig: Figure, axes, title: str, ylabel: str | None, log: bool = False, handles=None) -> Figure:
    """Grid, labels, time axis in seconds, one legend outside the data (right; none with
    ``handles=False``, where the caller has placed legends), title."""
    for ax in axes:
        ax.grid(True, lw=0.3)
        if log:
            ax.set_yscale("log", nonpositive="mask")
        elif isinstance(ax.yaxis.get_major_formatter(), ScalarFormatter):
            ax.ticklabel_format(axis="y", useOffset=False)  # a tick reads as its value, not "1 + 1e-5"
        ax.tick_params(which="both", labelsize=7)
    rows, cols = axes[0].get_gridspec().get_geometry()
    for i, ax in enumerate(axes):
        if not ax.has_data():  # a grid cell left over, or a component no run has
            ax.set_visible(False)
        elif i >= (rows - 1) * cols or not axes[i + cols].has_data():  # the lowest panel of its column
            ax.xaxis.set_tick_params(labelbottom=True)
            ax.set_xlabel("time [s]", fontsize=8)
    if ylabel is not None:
        for ax in axes[::cols]:
            ax.set_ylabel(ylabel, fontsize=8)
    if handles is None:
        handles = {line.get_label(): line for ax in axes for line in ax.get_lines()
                   if not line.get_label().startswith("_")}
    if handles is not False:
        fig.legend(list(handles.values()), list(handles), loc="outside right upper", fontsize=7, frameon=False)
    fig.suptitle(title, fontsize=9)
    return fig


def _plot(ax, t_s, y, *, step: bool, **style) -> None:
    if step:
        ax.step(t_s, y, where="post", lw=0.9, **style)
    else:
        ax.plot(t_s, y, lw=0.9, **style)


def _run_title(rec, what: str, figure: str | None = None) -> str:
    """The run, then ``what``; the paper's figure number where the scenario names one for ``figure``."""
    s = rec.summary
    paper = ((rec.properties.get("scenario") or {}).get("paper_figures") or {}).get(figure)
    return (f"{s['scenario']} ({s['plant']}, seed {s['seed']}, {s['duration_s']:g} s): {what}"
            + (f" (cf. paper Fig. {paper})" if paper else ""))


def _present(q: Quantity, recs) -> bool:
    """Whether any run has ``q`` (and, for the excitation, a non-zero one)."""
    have = [r.scalars[q.entity][1] for r in recs if q.entity in r.scalars]
    return bool(have) and (q.name != "excitation" or any(np.any(v != 0) for v in have))


def run_figures(rec) -> dict[str, Figure]:
    """``{name: Figure}`` of one run recording."""
    figs = {}
    for q in QUANTITIES:
        if not _present(q, [rec]):
            continue
        t_s, v = rec.scalars[q.entity]
        fig, (ax,) = _figure()
        for column, (label, color, style) in zip(v.T, _members(q, v.shape[1])):
            _plot(ax, t_s, column, step=q.step, color=color, ls=style, label=label)
        figs[q.name] = _finish(fig, [ax], _run_title(rec, q.title, q.name), q.ylabel, q.log)
    figs["axes"] = _axes_figure([rec], ["run"])
    payoff = payoff_figure(rec.summary, _run_title(rec, "what the calibration buys (payoff slews)"))
    if payoff is not None:
        figs["payoff"] = payoff
    return figs


def overlay_figures(recs, labels: list[str]) -> dict[str, Figure]:
    """``{name: Figure}`` of several run recordings: a panel per component, a colour per run."""
    figs = {}
    colors = [_rgb(PALETTE[i % len(PALETTE)]) for i in range(len(recs))]
    for q in QUANTITIES:
        if not _present(q, recs):
            continue
        k = max(r.scalars[q.entity][1].shape[1] for r in recs if q.entity in r.scalars)
        names = [m[0] for m in _members(q, k)]
        fig, axes = _figure(*_grid(k, q.members))
        for rec, label, color in zip(recs, labels, colors):
            if q.entity not in rec.scalars:
                continue
            t_s, v = rec.scalars[q.entity]
            for ax, column in zip(axes, v.T):
                _plot(ax, t_s, column, step=q.step, color=color, label=label)
        if k > 1:
            for ax, name in zip(axes, names):
                ax.set_title(name, fontsize=8)
        figs[q.name] = _finish(fig, axes, f"{q.title}, {len(recs)} runs", q.ylabel, q.log)
    figs["axes"] = _axes_figure(recs, labels)
    figs["compare"] = compare_figure({label: reduced_series(rec) for rec, label in zip(recs, labels)})
    return figs


def _axes_figure(recs, labels: list[str]) -> Figure:
    """True (dashed) and estimated (solid) spin-axis components a_i = (x, y, z) over time."""
    estimates = [rec.temporal[("world/bus/axes_estimated", "Arrows3D:vectors")] for rec in recs]
    trues = [np.asarray(rec.static[("world/bus/axes_true", "Arrows3D:vectors")][0], dtype=float).ravel()
             for rec in recs]
    n_w = max(len(t) for t in trues) // 3
    if len(recs) == 1:
        fig, axes = _figure(*_grid(n_w, "wheel"))
        (t_s, est), truth = estimates[0], trues[0]
        for i, ax in enumerate(axes[:n_w]):
            for j, c in enumerate("xyz"):
                color = _rgb(XYZ_COLORS[j])
                ax.plot(t_s, est[:, 3 * i + j], lw=0.9, color=color, label=rf"$\hat a_{c}$ estimated")
                ax.axhline(truth[3 * i + j], lw=0.9, ls="--", color=color, label=rf"$a_{c}$ true")
            ax.set_title(f"wheel {i + 1}", fontsize=8)
        return _finish(fig, axes, _run_title(recs[0], "true and estimated spin axes"), "axis component [-]")
    fig, axes = _figure(n_w, 3)
    colors = [_rgb(PALETTE[i % len(PALETTE)]) for i in range(len(recs))]
    # One truth for all runs: one black dashed line; truths that differ: dashed in each run's colour.
    shared = all(len(t) == len(trues[0]) and np.array_equal(t, trues[0]) for t in trues)
    for (t_s, est), truth, label, color in zip(estimates, trues, labels, colors):
        for m, ax in enumerate(axes[: est.shape[1]]):
            ax.plot(t_s, est[:, m], lw=0.9, color=color, label=label)
            if not shared:
                ax.axhline(truth[m], lw=0.7, ls="--", color=color)
    if shared:
        for m, ax in enumerate(axes[: len(trues[0])]):
            ax.axhline(trues[0][m], lw=0.7, ls="--", color="k")
    for m, ax in enumerate(axes):
        ax.set_title(f"$a_{{{m // 3 + 1}{'xyz'[m % 3]}}}$", fontsize=8)
    handles = {label: Line2D([], [], color=c, lw=0.9) for label, c in zip(labels, colors)}
    handles["true (dashed)" if shared else "true (dashed, the run's colour)"] = Line2D(
        [], [], color="k" if shared else "grey", lw=0.7, ls="--")
    return _finish(fig, axes, f"true (dashed) and estimated spin axes, {len(recs)} runs", "axis component [-]",
                   handles=handles)


def reduced_series(rec) -> dict[str, tuple]:
    """The comparison's quantities of one run recording, ``{quantity: (t_s, values (T,))}``,
    reduced as ``testbed compare`` reduces them (:data:`testbed.recording.write.COMPARED`)."""
    return {q: (rec.scalars[src][0], reduce(rec.scalars[src][1]))
            for q, (src, reduce) in COMPARED.items() if src in rec.scalars}


def compare_figure(series: dict[str, dict]) -> Figure:
    """The comparison's quantities, a panel each, a colour per run; ``series`` is
    ``{label: {quantity: (t_s, values)}}`` (:func:`reduced_series`, or a compare recording)."""
    present = [q for q in COMPARE_AXES if any(q in s for s in series.values())]
    fig, axes = _figure(*_grid(len(present), "scalar"))
    for i, (label, quantities) in enumerate(series.items()):
        for ax, q in zip(axes, present):
            if q in quantities:
                t_s, v = quantities[q]
                ax.plot(t_s, np.ravel(v), lw=0.9, color=_rgb(PALETTE[i % len(PALETTE)]), label=label)
    for ax, q in zip(axes, present):
        ax.set_ylabel(COMPARE_AXES[q][0], fontsize=8)
        if COMPARE_AXES[q][1]:
            ax.set_yscale("log", nonpositive="mask")
    return _finish(fig, axes, f"{len(series)} runs overlaid, a colour per run", None)


def compare_recording_series(rec) -> dict[str, dict]:
    """``{label: {quantity: (t_s, values)}}`` of a ``testbed compare`` recording."""
    out: dict[str, dict] = {label: {} for label in rec.summary}
    for entity, (t_s, v) in rec.scalars.items():
        _, quantity, label = entity.split("/", 2)
        out[label][quantity] = (t_s, v[:, 0])
    return out


def crosscheck_figure(rec) -> Figure:
    """|MuJoCo − analytic| per start (columns) and quantity (rows), log scale, with the targets."""
    starts = list(rec.summary)
    rows = [("omega_BN_B", r"$|\Delta\omega|$ [rad/s]"), ("nu", r"$|\Delta\nu|$ [rad/s]"),
            ("attitude_rad", "attitude error [rad]"), ("momentum_drift", r"$|H_N - H_N(0)|$ [N m s]")]
    fig, axes = _figure(len(rows), len(starts))
    axes = axes.reshape(len(rows), len(starts))
    for c, start in enumerate(starts):
        s = rec.summary[start]
        targets = {"omega_BN_B": TARGETS["max_omega_err_rel"] * s["max_omega"], "nu": TARGETS["max_nu_err"],
                   "attitude_rad": TARGETS["max_attitude_err"],
                   "momentum_drift": TARGETS["momentum_drift_rel_tumble"] * s["H0_norm"] if start == "tumble" else None}
        for r, (quantity, ylabel) in enumerate(rows):
            ax = axes[r, c]
            t_s, v = rec.scalars[f"{start}/error/{quantity}"]
            if quantity == "omega_BN_B":
                members = [(rf"$\omega_{x}$", _rgb(XYZ_COLORS[i])) for i, x in enumerate("xyz")]
            elif quantity == "nu":
                members = [(rf"$\nu_{i + 1}$", _rgb(col)) for i, col in enumerate(wheel_colors(v.shape[1]))]
            else:
                members = [(ylabel.split(" [")[0], (0.2, 0.2, 0.2))]
            for column, (label, color) in zip(v.T, members):
                ax.plot(t_s, np.abs(column), lw=0.9, color=color, label=label)
            if targets[quantity] is not None:
                ax.axhline(targets[quantity], color="k", ls="--", lw=0.8, label="target")
            ax.set_title(f"{start}", fontsize=8)
            ax.set_ylabel(ylabel, fontsize=8)
    for row in axes:  # a legend per row, right of it: ω and ν have their own colours
        handles = {line.get_label(): line for ax in row for line in ax.get_lines()}
        row[-1].legend(list(handles.values()), list(handles), loc="upper left", bbox_to_anchor=(1.02, 1),
                       fontsize=7, frameon=False)
    duration_s = rec.summary[starts[0]]["duration_s"]
    return _finish(fig, axes.ravel(), f"cross-check: MuJoCo truth minus analytic twin, {duration_s:g} s", None,
                   log=True, handles=False)


def build_figures(recordings) -> dict[str, Figure]:
    """``{file stem: Figure}`` for recordings read with :func:`testbed.recording.read_recording`.

    Run recordings are drawn together: one run alone, several overlaid (plus the comparison
    figure); each compare and cross-check recording gives its own. File stems are
    ``<prefix>_<figure>``: the recording's file name, or for several runs the name
    ``testbed compare`` would give them (:func:`testbed.recording.write.compare_name`).

    Raises
    ------
    ValueError
        A recording not written by the testbed.
    """
    runs = [r for r in recordings if r.kind == "run"]
    out: dict[str, Figure] = {}
    if len(runs) == 1:
        out.update({f"{runs[0].path.stem}_{k}": f for k, f in run_figures(runs[0]).items()})
    elif runs:
        prefix = compare_name([r.path for r in runs])
        out.update({f"{prefix}_{k}": f for k, f in overlay_figures(runs, run_labels([r.summary for r in runs])).items()})
    for rec in recordings:
        if rec.kind == "compare":
            out[f"{rec.path.stem}_compare"] = compare_figure(compare_recording_series(rec))
        elif rec.kind == "crosscheck":
            out[f"{rec.path.stem}_errors"] = crosscheck_figure(rec)
        elif rec.kind != "run":
            raise ValueError(f"{rec.path} is not a testbed recording; figures are drawn from run, compare and "
                             "cross-check recordings")
    return out


def save_figures(figures: dict[str, Figure], outdir, fmt: str = "png") -> list[Path]:
    """Write ``{stem: Figure}`` as ``outdir/<stem>.<fmt>``; return the paths.

    Raises
    ------
    ValueError
        An unknown format.
    """
    if fmt not in FORMATS:
        raise ValueError(f"figure format {fmt!r}: choose from {', '.join(FORMATS)}")
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    # Claimed together (testbed.outputs.AtomicFiles): of two commands writing one folder, one wins.
    with matplotlib.rc_context({"svg.hashsalt": "testbed"}), AtomicFiles() as files:  # fixed SVG ids
        for stem, fig in figures.items():
            files.stage(outdir / f"{stem}.{fmt}", figure_bytes(fig, fmt, dpi=DPI, metadata=SAVE_METADATA[fmt]))
        return files.commit()


def figure_bytes(fig: Figure, fmt: str, dpi: int, **savefig) -> bytes:
    """``fig`` as a file of format ``fmt`` (png, svg, pdf)."""
    data = io.BytesIO()
    fig.savefig(data, format=fmt, dpi=dpi, **savefig)
    return data.getvalue()


def write_figures(recordings, outdir, fmt: str = "png") -> list[Path]:
    """:func:`build_figures` then :func:`save_figures`: the figures of ``recordings`` in ``outdir``."""
    return save_figures(build_figures(recordings), outdir, fmt)
