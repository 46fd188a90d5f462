"""PNG figures of one run, laid out like the paper's Figs. 2-18."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure  # no pyplot: no backend to choose, nothing global to change

from testbed.outputs import write_bytes_atomic
from testbed.run import RunSeries, RunSummary

# name -> (series key, y label, legend prefix, time key)
PANELS = {
    "bus_rate": ("omega_BN_B", r"$\omega$ [rad/s]", r"$\omega_{%s}$", "t"),
    "wheel_rates": ("nu", r"$\nu$ [rad/s]", r"$\nu_{%s}$", "t"),
    "param_error": ("theta_error", r"$\hat\theta - \theta$ [-]", None, "t"),
    "momentum_error": ("h_error", r"$\hat h - h$ [N m s]", r"$\tilde h_{%s}$", "t"),
    "excitation": ("n", r"$n$ [rad/s$^2$]", r"$n_{%s}$", "t_cmd"),
    "rho": ("rho", r"$\rho$ [-]", None, "t_cmd"),
    "max_sigma": ("max_sigma", r"max 1$\sigma$ of $P$ [-]", None, "t"),
}
AXES = "xyz"


def _labels(prefix: str | None, width: int, key: str) -> list[str | None]:
    if prefix is None:
        return [None] * width
    names = AXES if key in ("omega_BN_B", "h_error") else [str(i + 1) for i in range(width)]
    return [prefix % names[i] for i in range(width)]


def panels_for(series: RunSeries) -> list[str]:
    """The panels that carry information for this run (no excitation plot without excitation)."""
    out = ["bus_rate", "wheel_rates", "param_error", "momentum_error"]
    if np.any(series.n != 0):
        out.append("excitation")
    if np.any(np.isfinite(series.rho)):
        out.append("rho")
    if np.any(np.isfinite(series.max_sigma)):
        out.append("max_sigma")
    return out


def save_png(fig: Figure, path: str | Path, dpi: int) -> Path:
    """Write ``fig`` as a PNG atomically (:func:`testbed.outputs.write_bytes_atomic`)."""
    png = io.BytesIO()
    fig.savefig(png, format="png", dpi=dpi)
    return write_bytes_atomic(path, png.getvalue())


def write_figures(summary: RunSummary, series: RunSeries, outdir: str | Path, paper_figures: dict | None = None) -> list[Path]:
    """Write one PNG per panel into ``outdir`` (each atomically); return the paths."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    times = {"t": series.t, "t_cmd": series.t[:-1]}
    paths = []
    for name in panels_for(series):
        key, ylabel, prefix, tkey = PANELS[name]
        y = np.asarray(getattr(series, key))
        y = y[:, None] if y.ndim == 1 else y
        fig = Figure(figsize=(7, 3.6), constrained_layout=True)
        ax = fig.subplots()
        for col, label in zip(y.T, _labels(prefix, y.shape[1], key)):
            ax.plot(times[tkey], col, lw=0.8, label=label)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(ylabel)
        fig_no = (paper_figures or {}).get(name)
        ax.set_title(f"{summary.scenario} ({summary.plant}, seed {summary.seed})"
                     + (f" — cf. paper Fig. {fig_no}" if fig_no else ""), fontsize=9)
        ax.grid(True, lw=0.3)
        if prefix is not None and y.shape[1] <= 4:
            ax.legend(fontsize=8, ncol=y.shape[1], loc="best")
        path = outdir / f"{summary.scenario}_{name}.png"
        paths.append(save_png(fig, path, dpi=110))
    return paths
