"""The payoff figure of a controlled run: what its calibration buys, one bar per allocation."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from testbed.recording.streams import PALETTE

#: (metric of testbed.control.payoff.flight_metrics, panel title, scale to the unit shown)
PANELS = (("allocation_error_rms", "torque allocation error, RMS [%]", 100.0),
          ("slew_pointing_rms_arcsec", "slew pointing error, RMS [arcsec]", 1.0),
          ("slew_pointing_peak_arcsec", "slew pointing error, peak [arcsec]", 1.0),
          ("settling_max_s", "settling time, worst slew [s]", 1.0))


def payoff_figure(summary: dict, title: str) -> Figure | None:
    """Bars of the payoff metrics per allocation flown (None without a payoff in ``summary``)."""
    control = summary.get("control") or {}
    allocations = list(dict.fromkeys(k[len("payoff_"):].split("_", 1)[0] for k in control if k.startswith("payoff_")))
    if not allocations:
        return None
    fig = Figure(figsize=(8.0, 4.5), layout="constrained")
    for ax, (metric, label, scale) in zip(fig.subplots(1, len(PANELS)).ravel(), PANELS):
        values = [scale * (control[f"payoff_{a}_{metric}"] if control[f"payoff_{a}_{metric}"] is not None else np.nan)
                  for a in allocations]
        ax.bar(allocations, values, color=[tuple(c / 255 for c in PALETTE[i]) for i in range(len(allocations))])
        ax.set_title(label, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, axis="y", lw=0.3)
    fig.suptitle(title, fontsize=9)
    return fig
