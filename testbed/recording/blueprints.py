"""Default blueprints (view layouts) of run, cross-check and comparison recordings.

Every time-series view opens on the whole run, 0 .. T seconds of ``sim_time`` (T the end
of the recorded data): without an x range the viewer opens a plot on a window of a few tens
of seconds around the time cursor, which sits at the end, so a convergence curve is never
seen. The range is absolute, so the blueprint states the span the viewer must show and a
test can compare it with the run's duration. The time panel opens on ``sim_time``.
"""

from __future__ import annotations

import rerun as rr
import rerun.blueprint as rrb

from testbed.recording.streams import TIMELINE

COMPARE_TITLES = {
    "param_error_norm": "|θ̂ − θ|", "max_axis_error_deg": "worst axis error [deg]",
    "excitation_norm": "|n| [rad/s²]", "trace_P": "trace P", "h_error_norm": "|ĥ − h| [N m s]",
}

def series_view(entity: str, title: str, end_s: float):
    """A time-series view of ``entity`` titled ``title`` whose x axis spans 0 .. ``end_s`` [s]."""
    whole_run = rr.TimeRange(start=rr.TimeRangeBoundary.absolute(seconds=0.0),
                             end=rr.TimeRangeBoundary.absolute(seconds=float(end_s)))
    return rrb.TimeSeriesView(origin=entity, name=title, axis_x=rrb.TimeAxis(view_range=whole_run))


def blueprint_of(layout):
    """``layout`` (a container of views) as a recording's blueprint, with the testbed's panels."""
    # The side panels collapsed and the time panel down to its controls (timeline, time, play):
    # the views get the window. Each opens again from the viewer's top bar.
    return rrb.Blueprint(layout, rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
                         rrb.TimePanel(timeline=TIMELINE, state="collapsed"))


def run_blueprint(logged: set[str], end_s: float, drift_unit: str = "N m s"):
    """3D and document left; the identification story right, most telling plots on top.
    ``end_s`` [s]: the end of the run's data, where every plot's x axis ends; ``drift_unit``:
    the unit ``telemetry/H_N_drift`` is written in (:func:`~testbed.recording.streams.readable_scale`)."""

    def views(*pairs):
        return [series_view(e, title, end_s) for e, title in pairs if e in logged]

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
                  views(("telemetry/H_N_drift", f"momentum drift |H_N(t) − H_N(0)| [{drift_unit}]")),
                  views(("estimate/gram_eig", "wheel-rate Gram eigenvalues [rad²/s²]"),
                        ("estimate/info_min_eig", "weakest information eigenvalues"),
                        ("health/drive_accel_error", "drive error [rad/s²]")))
    left = rrb.Vertical(
        rrb.Spatial3DView(origin="world", name="bus, spin axes (true green, estimated orange), momenta"),
        rrb.TextDocumentView(origin="run/metadata", name="run"), row_shares=[3, 2])
    orbit = row(views(("orbit/environment_torque_B", "environment torque τ_B [N m]")),
                views(("orbit/H_N_true", "true H_N [N m s]"), ("orbit/H_N_predicted", "filter's H_N [N m s]"),
                      ("orbit/H_N_prediction_error", "filter's H_N − true [N m s]")),
                views(*((f"orbit/residual_torque_{c}", f"residual torque d_{c} [N m], estimate ± 3σ") for c in "xyz")))
    rows = [estimate, motion, details] + ([orbit] if any(e.startswith("orbit/") for e in logged) else [])
    right = rrb.Vertical(*rows, row_shares=[3, 3, 2, 2][: len(rows)])
    return blueprint_of(rrb.Horizontal(left, right, column_shares=[2, 3]))


def crosscheck_blueprint(starts: list[str], end_s: float):
    """A tab per start (a grid of both plants' rates and their differences), the document beside."""
    tabs = []
    for start in starts:
        tabs.append(rrb.Grid(*(series_view(f"{start}/{entity}", f"{start}: {title}", end_s) for entity, title in (
            ("omega_BN_B", "ω_BN_B [rad/s], MuJoCo wide, analytic thin"),
            ("nu", "ν [rad/s], MuJoCo wide, analytic thin"), ("error/omega_BN_B", "ω error [rad/s]"),
            ("error/nu", "ν error [rad/s]"), ("error/attitude_rad", "attitude error [rad]"),
            ("error/momentum_drift", "momentum drift |H_N − H_N(0)| [N m s]"))), grid_columns=2, name=start))
    return blueprint_of(rrb.Horizontal(rrb.Tabs(*tabs), rrb.TextDocumentView(origin="crosscheck/metadata",
                                                                          name="cross-check"),
                                     column_shares=[3, 1]))


def compare_blueprint(present: list[str], end_s: float):
    """The compared quantities in a grid over the document's table of runs."""
    plots = [series_view(f"compare/{q}", COMPARE_TITLES[q], end_s) for q in present]
    return blueprint_of(rrb.Vertical(rrb.Grid(*plots, grid_columns=2),
                                   rrb.TextDocumentView(origin="compare/metadata", name="runs"),
                                   row_shares=[4, 1]))
