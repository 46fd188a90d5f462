"""Default blueprints (view layouts) of run, cross-check and comparison recordings.

Every time-series view opens on the whole run: without an x range the viewer opens a plot
on a window of a few tens of seconds around the time cursor, which sits at the end, so a
convergence curve is never seen. The range is unbounded at both ends (the data's extent
on whichever timeline is active) rather than ``absolute(seconds=0)`` ..
``absolute(seconds=T)``: an absolute boundary is read in the active timeline's own units,
nanoseconds on ``sim_time`` and counts on ``sim_seconds``, so no absolute range serves
both timelines (0 .. 5000 s on ``sim_seconds`` would be 0 .. 5e12). The time panel opens on
``sim_seconds`` (see :mod:`testbed.recording.streams`).
"""

from __future__ import annotations

import rerun as rr
import rerun.blueprint as rrb

from testbed.recording.streams import SECONDS_TIMELINE

COMPARE_TITLES = {
    "param_error_norm": "|θ̂ − θ|", "max_axis_error_deg": "worst axis error [deg]",
    "excitation_norm": "|n| [rad/s²]", "trace_P": "trace P", "h_error_norm": "|ĥ − h| [N m s]",
}

WHOLE_RUN = rr.TimeRange(start=rr.TimeRangeBoundary.infinite(), end=rr.TimeRangeBoundary.infinite())


def series_view(entity: str, title: str):
    return rrb.TimeSeriesView(origin=entity, name=title, axis_x=rrb.TimeAxis(view_range=WHOLE_RUN))


def _blueprint(layout):
    return rrb.Blueprint(layout, rrb.TimePanel(timeline=SECONDS_TIMELINE))


def run_blueprint(logged: set[str]):
    """3D and document left; the identification story right, most telling plots on top."""

    def views(*pairs):
        return [series_view(e, title) for e, title in pairs if e in logged]

    def row(*cells):
        cells = [c for c in cells if c]
        return rrb.Horizontal(*[c[0] if len(c) == 1 else rrb.Tabs(*c) for c in cells])

    estimate = row(views(("estimate/theta_error_norm", "parameter error |θ̂ − θ|")),
                   views(("estimate/axis_error_deg", "axis errors [deg]")),
                   views(("estimate/trace_P", "trace P"), ("estimate/max_sigma", "max 1σ of P")))
    motion = row(views(("telemetry/nu", "wheel rates ν [rad/s]")),
                 views(("telemetry/omega_BN_B", "bus rate ω_BN_B [rad/s]")),
                 views(("excitation/n", "excitation n [rad/s²]"), ("excitation/n_norm", "|n| [rad/s²]"),
                       ("excitation/rho", "RH weight ρ")))
    details = row(views(("control/pointing_error_arcsec", "pointing error [arcsec]"),
                        ("control/torque_B", "control torque L_B [N m]")),
                  views(("estimate/theta_error", "θ̂ − θ components")),
                  views(("estimate/h_error", "momentum estimate error ĥ − h [N m s]")),
                  views(("telemetry/H_N", "total momentum H_N [N m s]")),
                  views(("estimate/gram_eig", "wheel-rate Gram eigenvalues [rad²/s²]"),
                        ("estimate/info_min_eig", "weakest information eigenvalues"),
                        ("health/drive_accel_error", "drive error [rad/s²]")))
    left = rrb.Vertical(
        rrb.Spatial3DView(origin="world", name="bus, spin axes (true green, estimated orange), momentum"),
        rrb.TextDocumentView(origin="run/metadata", name="run"), row_shares=[3, 2])
    right = rrb.Vertical(estimate, motion, details, row_shares=[3, 3, 2])
    return _blueprint(rrb.Horizontal(left, right, column_shares=[2, 3]))


def crosscheck_blueprint(starts: list[str]):
    tabs = []
    for start in starts:
        tabs.append(rrb.Grid(
            series_view(f"{start}/omega_BN_B", f"{start}: ω_BN_B [rad/s], MuJoCo wide, analytic thin"),
            series_view(f"{start}/nu", f"{start}: ν [rad/s], MuJoCo wide, analytic thin"),
            series_view(f"{start}/error/omega_BN_B", f"{start}: ω error [rad/s]"),
            series_view(f"{start}/error/nu", f"{start}: ν error [rad/s]"),
            series_view(f"{start}/error/attitude_rad", f"{start}: attitude error [rad]"),
            series_view(f"{start}/error/momentum_drift", f"{start}: momentum drift [N m s]"),
            grid_columns=2, name=start))
    return _blueprint(rrb.Horizontal(rrb.Tabs(*tabs), rrb.TextDocumentView(origin="crosscheck/metadata",
                                                                          name="cross-check"),
                                     column_shares=[3, 1]))


def compare_blueprint(present: list[str]):
    plots = [series_view(f"compare/{q}", COMPARE_TITLES[q]) for q in present]
    return _blueprint(rrb.Vertical(rrb.Grid(*plots, grid_columns=2),
                                   rrb.TextDocumentView(origin="compare/metadata", name="runs"),
                                   row_shares=[4, 1]))
