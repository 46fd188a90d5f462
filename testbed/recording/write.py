"""Rerun recordings of runs, cross-checks and comparisons, and reading them back.

Every recording lives on the timeline ``sim_time`` (a duration, seconds of simulated time)
and carries a recording property ``testbed`` (``kind``, the summary as JSON, the command
that reproduces it) that ``testbed info`` reads without a viewer, a static markdown
document, and a default blueprint stored in the same file. Data are sent in columns
(``send_columns``), one call per entity, so recording costs milliseconds per run.

Run recording (application ``testbed-run``)
-------------------------------------------
``world``                       3D, right-handed, z up; the inertial frame N
``world/H_N``                   total angular momentum H_N (eq. 1 rotated to N) [arrow]
``world/bus``                   transform ``q_BN`` (bus to N), bus frame axes
``world/bus/box``               the bus (wireframe box)
``world/bus/axes_true``         true spin axes a_i (static arrows, green)
``world/bus/axes_estimated``    estimated axes from theta_hat (arrows that move, orange)
``world/bus/h_B``               wheel momentum h_B = I_w sum nu_i a_i (eq. 4) [arrow]
``world/bus/J_omega_B``         bus momentum J omega [arrow]; with H = 0 it cancels h_B
``telemetry/omega_BN_B``        bus rate [rad/s], x y z
``telemetry/nu``                wheel rates [rad/s], one line per wheel
``telemetry/H_N``               total momentum in N [N m s] (constant: no external torque)
``excitation/n``                null motion excitation n [rad/s^2], held on [t_k, t_k+1)
``excitation/n_norm``           |n| [rad/s^2]
``excitation/rho``              RH-NME weight (only for the receding-horizon planner)
``estimate/theta_error``        theta_hat - theta, components a1x .. a4z
``estimate/theta_error_norm``   |theta_hat - theta|
``estimate/axis_error_deg``     angle between estimated and true axis [deg], per wheel
``estimate/trace_P``            trace of the covariance (only with one, i.e. RLS)
``estimate/max_sigma``          largest 1-sigma of P (only with a covariance)
``estimate/h_error``            h_hat - h = Y_1(nu)(theta_hat - theta) [N m s]
``estimate/gram_eig``           eigenvalues of the wheel-rate Gram sum nu nu^T [rad^2/s^2]:
                                a direction the rates never visit stays at 0 (identifiability)
``estimate/info_min_eig``       the weakest information eigenvalue per wheel direction
``health/drive_accel_error``    |achieved - commanded| wheel acceleration per command [rad/s^2]
``health/planner_fallback``     1 where the planner failed and n = 0 was used
``health/covariance_repaired``  1 where P had lost symmetry or definiteness and was repaired
``run/metadata``                the markdown document: configuration, seed, versions,
                                git revision, reproducing command, final summary

Momentum arrows are drawn at :data:`MOMENTUM_DISPLAY_M_PER_NMS` metres per N m s (the spin
axes are unit arrows). The blueprint puts the 3D view and the document on the left,
parameter error, axis errors and covariance top right, wheel rates, bus rate and
excitation below them, the error components and the momentum at the bottom.

Cross-check recording (application ``testbed-crosscheck``)
-----------------------------------------------------------
Per start (``rest``, ``tumble``): ``<start>/omega_BN_B/{mujoco,analytic}`` and
``<start>/nu/{mujoco,analytic}`` overlaid (MuJoCo wide, analytic thin, same colours), and
``<start>/error/omega_BN_B`` and ``<start>/error/nu`` (MuJoCo minus analytic),
``<start>/error/attitude_rad`` and ``<start>/error/momentum_drift`` (|H_N(t) - H_N(0)| of
the MuJoCo truth [N m s]); the document ``crosscheck/metadata``. ``testbed crosscheck``
records only when given ``--out``: the cross-check is an acceptance test first.

Side by side: ``testbed compare`` (application ``testbed-compare``)
--------------------------------------------------------------------
Reads run recordings back and writes one recording whose plots overlay the runs, one line
per run with the same colour in every plot: ``compare/param_error_norm/<label>``,
``compare/max_axis_error_deg/<label>`` (the worst wheel, the number a requirement is
written against), ``compare/excitation_norm/<label>``, ``compare/trace_P/<label>`` (runs
with a covariance) and ``compare/h_error_norm/<label>``, plus the document
``compare/metadata`` with a table of the runs. Labels are ``<scenario>-seed<N>``, with the
plant and then a counter appended where that is not unique. A combined file was chosen
over runs that share an application id because it overlays the curves in one plot (the
question a GNC engineer asks: does case 3 converge faster than case 2?), is one file to
hand on, and keeps each run's own layout intact. Opening several run recordings at once
(``testbed view A.rrd B.rrd``) also works: they share the run layout and the viewer
switches between them.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import os
import platform
import shlex
import subprocess
import sys
import uuid
import warnings
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb
from rerun.chunk import RrdReader
from scipy.spatial.transform import Rotation

TIMELINE = "sim_time"
APP_RUN, APP_CROSSCHECK, APP_COMPARE = "testbed-run", "testbed-crosscheck", "testbed-compare"
PROPERTY = "testbed"  # the recording property that holds kind, summary and command
MOMENTUM_DISPLAY_M_PER_NMS = 5.0  # 0.2 N m s (a wheel at 200 rad/s) draws 1 m long
BUS_HALF_SIZE_M = 0.4
PACKAGES = {"mujoco": "mujoco", "numpy": "numpy", "scipy": "scipy", "filterpy": "filterpy",
            "rerun-sdk": "rerun"}  # distribution -> module

GREEN, ORANGE, BLUE, PURPLE, WHITE, GREY = ((80, 200, 120), (255, 150, 40), (80, 160, 255),
                                            (200, 120, 255), (235, 235, 235), (160, 160, 160))
XYZ_COLORS = ((230, 80, 80), (80, 190, 80), (80, 130, 240))
PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
           (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))


# ----------------------------------------------------------------------------- writing


def check_output_path(path) -> Path:
    """Create the folder of an ``.rrd`` output path and make sure it can be written.

    Called before a run so that a bad ``--out`` is refused before minutes of simulation.

    Raises
    ------
    ValueError
        The path does not end in ``.rrd``, is a directory, or cannot be created or written.
    """
    path = Path(path)
    if path.suffix != ".rrd":
        raise ValueError(f"--out {path} must end in .rrd (the Rerun viewer recognises recordings by it)")
    if path.is_dir():
        raise ValueError(f"--out {path} is a directory; give a file name ending in .rrd")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ValueError(f"--out {path}: cannot create folder {path.parent}: {e.strerror}") from None
    probe = path.parent / f".{path.name}.{uuid.uuid4().hex[:8]}.probe"
    try:
        probe.touch()
        probe.unlink()
    except OSError as e:
        raise ValueError(f"--out {path}: cannot write into {path.parent}: {e.strerror}") from None
    if path.exists() and not (path.is_file() and os.access(path, os.W_OK)):
        raise ValueError(f"--out {path} exists and is not a writable regular file")
    return path


def write_run_recording(result, scn, path, command: str) -> Path:
    """Write one identification run as a Rerun recording.

    Parameters
    ----------
    result : testbed.run.loop.RunResult
        Summary and series of the run; a stopped run (``summary["status"]`` not
        "completed") is recorded as far as it went.
    scn : testbed.config.scenario.Scenario
        The scenario that was run (its configuration goes into the document).
    path : str or Path
        Output ``.rrd`` file.
    command : str
        The shell command that reproduces the run.

    Returns
    -------
    Path
        The written file.
    """
    S, s = result.series, result.summary
    sc = scn.spacecraft
    t_s = S["t"]
    n_w = sc.n_wheels
    A_true = S["theta_true"].reshape(n_w, 3)  # rows a_i
    J_B = sc.J_B_array
    h_B = sc.I_spin * S["nu"] @ A_true  # eq. (4)
    J_omega_B = S["omega_BN_B"] @ J_B.T
    H_N = Rotation.from_quat(S["q_BN"], scalar_first=True).apply(h_B + J_omega_B)  # eq. (1) in N
    t_cmd_s, n_cmd = t_s[: len(S["n"])], S["n"]
    wheels = [f"{i + 1}" for i in range(n_w)]

    plots = [  # (entity, times, values, legend names, colours, step interpolation)
        ("telemetry/omega_BN_B", t_s, S["omega_BN_B"], ["ω_x", "ω_y", "ω_z"], XYZ_COLORS, False),
        ("telemetry/nu", t_s, S["nu"], [f"ν_{w}" for w in wheels], None, False),
        ("telemetry/H_N", t_s, H_N, ["H_x", "H_y", "H_z"], XYZ_COLORS, False),
        ("excitation/n", t_cmd_s, n_cmd, [f"n_{w}" for w in wheels], None, True),
        ("excitation/n_norm", t_cmd_s, np.linalg.norm(n_cmd, axis=1), ["|n|"], None, True),
        ("excitation/rho", t_cmd_s, S["rho"], ["ρ"], None, True),
        ("estimate/theta_error", t_s, S["theta_error"], [f"a{w}{c}" for w in wheels for c in "xyz"], None, False),
        ("estimate/theta_error_norm", t_s, np.linalg.norm(S["theta_error"], axis=1), ["|θ̂ − θ|"], None, False),
        ("estimate/axis_error_deg", t_s, S["axis_error_deg"], [f"a{w}" for w in wheels], None, False),
        ("estimate/trace_P", t_s, S["trace_P"], ["trace P"], None, False),
        ("estimate/max_sigma", t_s, S["max_sigma"], ["max 1σ"], None, False),
        ("estimate/h_error", t_s, S["h_error"], ["x", "y", "z"], XYZ_COLORS, False),
        ("estimate/gram_eig", t_s, S["gram_eig"], [f"g{i + 1}" for i in range(n_w)], None, False),
        ("estimate/info_min_eig", t_s, S["info_min_eig"], [f"λ{i + 1}" for i in range(n_w)], None, False),
        ("health/drive_accel_error", t_cmd_s, S["drive_error"], ["|ν̇ achieved − commanded|"], None, True),
        ("health/planner_fallback", t_cmd_s, S["planner_fallback"].astype(float), ["n = 0 fallback"], None, True),
        ("health/covariance_repaired", t_s, S["covariance_repaired"].astype(float), ["P repaired"], None, True),
    ]
    # Leave out what the run does not have (no covariance, no rho, no command yet).
    plots = [p for p in plots if len(p[1]) and np.isfinite(p[2]).any()]
    logged = {p[0] for p in plots}

    rec = _open(path, APP_RUN, f"{s['scenario']} seed {s['seed']} ({s['plant']})", _run_blueprint(logged),
                kind="run", summary=s, command=command, extra={"scenario": _plain(dataclasses.asdict(scn))})
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log("world/bus", rr.TransformAxes3D(axis_length=0.6), static=True)
    rec.log("world/bus/box", rr.Boxes3D(half_sizes=[BUS_HALF_SIZE_M] * 3, colors=[GREY],
                                        fill_mode="MajorWireframe", labels=["bus"]), static=True)
    rec.log("world/bus/axes_true", rr.Arrows3D(vectors=A_true, colors=[GREEN],
                                               labels=[f"a{w}" for w in wheels]), static=True)
    time_cols = [rr.TimeColumn(TIMELINE, duration=t_s)]
    rec.send_columns("world/bus", indexes=time_cols,
                     columns=rr.Transform3D.columns(quaternion=S["q_BN"][:, [1, 2, 3, 0]]))  # wxyz -> xyzw
    rec.send_columns("world/bus/axes_estimated", indexes=time_cols,
                     columns=rr.Arrows3D.columns(vectors=S["theta_hat"].reshape(-1, 3)).partition([n_w] * len(t_s)))
    rec.log("world/bus/axes_estimated", rr.Arrows3D.from_fields(colors=[ORANGE], labels=[f"â{w}" for w in wheels]),
            static=True)
    scale = MOMENTUM_DISPLAY_M_PER_NMS
    for entity, vectors, color, label in (("world/bus/h_B", h_B, BLUE, "h wheels"),
                                          ("world/bus/J_omega_B", J_omega_B, PURPLE, "J ω bus"),
                                          ("world/H_N", H_N, WHITE, "H total")):
        rec.send_columns(entity, indexes=time_cols, columns=rr.Arrows3D.columns(vectors=scale * vectors))
        rec.log(entity, rr.Arrows3D.from_fields(colors=[color], labels=[f"{label} (1 m = {1 / scale:g} N m s)"]),
                static=True)
    for entity, times, values, names, colors, step in plots:
        _send_scalars(rec, entity, times, values, names, colors=colors, step=step)
    rec.log("run/metadata", rr.TextDocument(_run_document(result, scn, command), media_type=rr.MediaType.MARKDOWN),
            static=True)
    return _close(rec, path)


def write_crosscheck_recording(summaries: dict, traces: dict, path, command: str) -> Path:
    """Write the cross-check traces of every start: both plants overlaid and their differences.

    Parameters
    ----------
    summaries, traces : dict
        ``{start: summary}`` and ``{start: CrosscheckTrace}`` from
        :func:`testbed.run.crosscheck.run_crosscheck`.
    path : str or Path
        Output ``.rrd`` file.
    command : str
        The shell command that reproduces the cross-check.

    Returns
    -------
    Path
    """
    from testbed.run.crosscheck import TARGETS

    rec = _open(path, APP_CROSSCHECK, "cross-check MuJoCo vs analytic", _crosscheck_blueprint(list(traces)),
                kind="crosscheck", summary=summaries, command=command)
    for start, tr in traces.items():
        wheels = [f"{i + 1}" for i in range(tr.nu_mj.shape[1])]
        wheel_colors = [PALETTE[i % len(PALETTE)] for i in range(len(wheels))]
        for quantity, mj, an, names, colors in (("omega_BN_B", tr.omega_mj, tr.omega_an, ["ω_x", "ω_y", "ω_z"],
                                                 XYZ_COLORS),
                                                ("nu", tr.nu_mj, tr.nu_an, [f"ν_{w}" for w in wheels], wheel_colors)):
            for plant, values, width in (("mujoco", mj, 3.0), ("analytic", an, 1.0)):
                _send_scalars(rec, f"{start}/{quantity}/{plant}", tr.t, values, [f"{n} {plant}" for n in names],
                              colors=colors, widths=[width] * len(names))
            _send_scalars(rec, f"{start}/error/{quantity}", tr.t, mj - an, [f"Δ{n}" for n in names], colors=colors)
        _send_scalars(rec, f"{start}/error/attitude_rad", tr.t, tr.attitude_err, ["attitude error [rad]"])
        _send_scalars(rec, f"{start}/error/momentum_drift", tr.t, np.linalg.norm(tr.H_N_mj - tr.H_N_mj[0], axis=1),
                      ["|H_N − H_N(0)| [N m s]"])
    doc = "\n".join([
        "# Cross-check: MuJoCo truth vs the analytic twin", "",
        "Both plants receive the same zero-order-hold wheel command; differences are MuJoCo minus analytic.", "",
        "## Reproduce", "", "```sh", command, "```", "", f"git revision: {_git_revision()}", "",
        "## Summary per start", "",
        _table(["quantity", *summaries], [[k, *(_fmt(s[k]) for s in summaries.values())]
                                          for k in next(iter(summaries.values()))]), "",
        "## Targets", "", _table(["target", "value"], [[k, _fmt(v)] for k, v in TARGETS.items()]), "",
        "## Package versions", "", _versions_table(),
    ])
    rec.log("crosscheck/metadata", rr.TextDocument(doc, media_type=rr.MediaType.MARKDOWN), static=True)
    return _close(rec, path)


#: compare entity -> (run entity it comes from, reduction over the components of a sample)
COMPARED = {
    "param_error_norm": ("estimate/theta_error", lambda v: np.linalg.norm(v, axis=1)),
    "max_axis_error_deg": ("estimate/axis_error_deg", lambda v: v.max(axis=1)),
    "excitation_norm": ("excitation/n", lambda v: np.linalg.norm(v, axis=1)),
    "trace_P": ("estimate/trace_P", lambda v: v[:, 0]),
    "h_error_norm": ("estimate/h_error", lambda v: np.linalg.norm(v, axis=1)),
}
COMPARE_TITLES = {
    "param_error_norm": "|θ̂ − θ|", "max_axis_error_deg": "worst axis error [deg]",
    "excitation_norm": "|n| [rad/s²]", "trace_P": "trace P", "h_error_norm": "|ĥ − h| [N m s]",
}


def write_compare_recording(paths, out, command: str) -> Path:
    """Overlay several run recordings in one recording (see the module docstring).

    Parameters
    ----------
    paths : sequence of str or Path
        Run recordings written by :func:`write_run_recording`.
    out : str or Path
        Output ``.rrd`` file.
    command : str
        The shell command that reproduces the comparison.

    Returns
    -------
    Path

    Raises
    ------
    ValueError
        Fewer than one input, an unreadable input, or one that is not a run recording.
    """
    if not paths:
        raise ValueError("compare needs at least one run recording")
    runs = [read_recording(p) for p in paths]
    for p, r in zip(paths, runs):
        if r.kind != "run":
            raise ValueError(f"{p} is a {r.kind or 'non-testbed'} recording; compare takes `testbed run` recordings")
    labels = _unique_labels([r.summary for r in runs])
    present = [q for q, (src, _) in COMPARED.items() if any(src in r.scalars for r in runs)]
    rec = _open(out, APP_COMPARE, "compare " + " ".join(labels), _compare_blueprint(present),
                kind="compare", summary={label: r.summary for label, r in zip(labels, runs)}, command=command)
    for i, (label, r) in enumerate(zip(labels, runs)):
        color = [PALETTE[i % len(PALETTE)]]
        for quantity, (source, reduce) in COMPARED.items():
            if source in r.scalars:
                t_s, values = r.scalars[source]
                _send_scalars(rec, f"compare/{quantity}/{label}", t_s, reduce(values), [label], colors=color)
    rows = [[label, r.summary["scenario"], r.summary["plant"], r.summary["seed"], r.summary["status"],
             _fmt(r.summary["param_error_norm"]), _fmt(max(r.summary["axis_error_deg"])),
             _fmt(r.summary["trace_P"]), f"`{p}`"] for label, r, p in zip(labels, runs, paths)]
    doc = "\n".join([
        "# Runs side by side", "", "One line per run, the same colour in every plot.", "",
        _table(["label", "scenario", "plant", "seed", "status", "final |θ̂ − θ|", "worst axis [deg]",
                "trace P", "file"], rows), "",
        "## Reproduce", "", "```sh", command, "```", "", "Each run:", "", "```sh",
        *(r.command for r in runs), "```",
    ])
    rec.log("compare/metadata", rr.TextDocument(doc, media_type=rr.MediaType.MARKDOWN), static=True)
    return _close(rec, out)


def _unique_labels(summaries: list[dict]) -> list[str]:
    """``<scenario>-seed<N>``; add the plant, then a counter, where needed to be unique."""
    labels = [f"{s['scenario']}-seed{s['seed']}" for s in summaries]
    if len(set(labels)) < len(labels):
        labels = [f"{lab}-{s['plant']}" for lab, s in zip(labels, summaries)]
    seen: dict[str, int] = {}
    out = []
    for lab in labels:
        seen[lab] = seen.get(lab, 0) + 1
        out.append(lab if labels.count(lab) == 1 else f"{lab}-{seen[lab]}")
    return out


def _open(path, application_id: str, name: str, blueprint, *, kind: str, summary, command: str, extra=None):
    """A recording stream saving to ``path`` with the blueprint and the ``testbed`` property."""
    rec = rr.RecordingStream(application_id, recording_id=f"{kind}-{uuid.uuid4().hex}")
    rec.save(str(path), default_blueprint=blueprint)
    rec.send_recording_name(name)
    fields = {"kind": kind, "summary_json": json.dumps(summary), "command": command}
    fields.update({f"{k}_json": json.dumps(v) for k, v in (extra or {}).items()})
    rec.send_property(PROPERTY, rr.AnyValues(**fields))
    return rec


def _close(rec, path) -> Path:
    """Flush everything (the footer included) to the file."""
    rec.flush()
    rec.disconnect()
    return Path(path)


def _send_scalars(rec, entity: str, t_s: np.ndarray, values: np.ndarray, names: list[str], *,
                  colors=None, widths=None, step: bool = False) -> None:
    """One column batch of scalars (T, k) on ``sim_time`` plus its static legend and style."""
    values = np.asarray(values, dtype=float).reshape(len(t_s), -1)
    rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=t_s)],
                     columns=rr.Scalars.columns(scalars=values))
    rec.log(entity, rr.SeriesLines(names=names, colors=colors, widths=widths,
                                   interpolation_mode="StepAfter" if step else None), static=True)


# ---------------------------------------------------------------------------- blueprints


def _series_view(entity: str, title: str):
    return rrb.TimeSeriesView(origin=entity, name=title)


def _run_blueprint(logged: set[str]):
    """3D and document left; the identification story right, most telling plots on top."""

    def views(*pairs):
        return [_series_view(e, title) for e, title in pairs if e in logged]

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
    details = row(views(("estimate/theta_error", "θ̂ − θ components")),
                  views(("estimate/h_error", "momentum estimate error ĥ − h [N m s]")),
                  views(("telemetry/H_N", "total momentum H_N [N m s]")),
                  views(("estimate/gram_eig", "wheel-rate Gram eigenvalues [rad²/s²]"),
                        ("estimate/info_min_eig", "weakest information eigenvalues"),
                        ("health/drive_accel_error", "drive error [rad/s²]")))
    left = rrb.Vertical(
        rrb.Spatial3DView(origin="world", name="bus, spin axes (true green, estimated orange), momentum"),
        rrb.TextDocumentView(origin="run/metadata", name="run"), row_shares=[3, 2])
    right = rrb.Vertical(estimate, motion, details, row_shares=[3, 3, 2])
    return rrb.Blueprint(rrb.Horizontal(left, right, column_shares=[2, 3]))


def _crosscheck_blueprint(starts: list[str]):
    tabs = []
    for start in starts:
        tabs.append(rrb.Grid(
            _series_view(f"{start}/omega_BN_B", f"{start}: ω_BN_B [rad/s], MuJoCo wide, analytic thin"),
            _series_view(f"{start}/nu", f"{start}: ν [rad/s], MuJoCo wide, analytic thin"),
            _series_view(f"{start}/error/omega_BN_B", f"{start}: ω error [rad/s]"),
            _series_view(f"{start}/error/nu", f"{start}: ν error [rad/s]"),
            _series_view(f"{start}/error/attitude_rad", f"{start}: attitude error [rad]"),
            _series_view(f"{start}/error/momentum_drift", f"{start}: momentum drift [N m s]"),
            grid_columns=2, name=start))
    return rrb.Blueprint(rrb.Horizontal(rrb.Tabs(*tabs), rrb.TextDocumentView(origin="crosscheck/metadata",
                                                                             name="cross-check"),
                                        column_shares=[3, 1]))


def _compare_blueprint(present: list[str]):
    plots = [_series_view(f"compare/{q}", COMPARE_TITLES[q]) for q in present]
    return rrb.Blueprint(rrb.Vertical(rrb.Grid(*plots, grid_columns=2),
                                      rrb.TextDocumentView(origin="compare/metadata", name="runs"),
                                      row_shares=[4, 1]))


# ---------------------------------------------------------------------------- documents


def _run_document(result, scn, command: str) -> str:
    s = result.summary
    config = _plain(dataclasses.asdict(scn))
    top = {k: v for k, v in config.items() if not isinstance(v, dict)}
    sections = [f"### {k}\n\n{_table(['field', 'value'], [[f, _fmt(x, exact=True)] for f, x in v.items()])}\n"
                for k, v in config.items() if isinstance(v, dict) and v]
    status = s["status"] if s["status"] == "completed" else f"**{s['status']}**"
    return "\n".join([
        f"# {s['scenario']}: seed {s['seed']}, {s['plant']} plant", "", _escape(scn.description), "",
        f"Status: {status}; {s['completed_s']:g} s of {s['duration_s']:g} s simulated.", "",
        "## Reproduce", "", "```sh", command, "```", "", f"git revision: {_git_revision()}", "",
        "## Final summary", "", _table(["quantity", "value"], [[k, _fmt(v)] for k, v in s.items()]), "",
        "## What the views show", "",
        "- 3D: the bus box turns with the true attitude q_BN; green arrows are the true spin axes, orange ones "
        "the estimate θ̂ (they move as it converges); blue is the wheel momentum h, purple the bus momentum J ω, "
        f"white the total H_N, drawn at {MOMENTUM_DISPLAY_M_PER_NMS:g} m per N m s.",
        "- Plots: parameter error, axis errors and covariance on top; wheel rates, bus rate and excitation "
        "below; error components and momentum at the bottom. Time is `sim_time`, seconds of simulated time.", "",
        "## Scenario configuration", "",
        _table(["field", "value"], [[k, _fmt(v, exact=True)] for k, v in top.items()]), "",
        *sections,
        "## Package versions", "", _versions_table(),
    ])


def _plain(x):
    """Dataclass dicts with numpy scalars turned into Python numbers (JSON- and table-ready)."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    return x


def _fmt(v, exact: bool = False) -> str:
    """A table cell: floats to 6 digits, or round-trip exact (configuration) with ``exact``."""
    if isinstance(v, float):
        return repr(v) if exact else f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return "(" + ", ".join(_fmt(x, exact) for x in v) + ")"
    return _escape(str(v))


def _escape(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def package_versions() -> dict[str, str]:
    """Versions of Python and the packages a run depends on (their ``__version__``: a run has them imported)."""
    out = {"python": platform.python_version()}
    for dist, module in PACKAGES.items():
        try:
            out[dist] = importlib.import_module(module).__version__
        except (ImportError, AttributeError):
            out[dist] = "unknown"
    return out


def _versions_table() -> str:
    return _table(["package", "version"], [[k, v] for k, v in package_versions().items()])


def _git_revision() -> str:
    """``git rev-parse HEAD`` of the checkout holding this file, marked when it has local changes."""
    here = Path(__file__).resolve().parent

    def git(*args):
        return subprocess.run(["git", *args], cwd=here, capture_output=True, text=True, timeout=10)

    try:
        head = git("rev-parse", "HEAD")
        if head.returncode != 0:
            return "unknown"
        dirty = git("status", "--porcelain", "--untracked-files=no").stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head.stdout.strip() + (" (with uncommitted changes)" if dirty else "")


def shell_command(argv: list[str]) -> str:
    """A ``testbed ...`` command line, quoted for a POSIX shell."""
    return shlex.join(["testbed", *argv])


# ---------------------------------------------------------------------------- reading


@dataclass
class Recording:
    """What a recording file holds, read back with ``rerun.chunk.RrdReader``.

    Attributes
    ----------
    path : Path
    application_id, recording_id : str
    kind : str or None
        "run", "crosscheck" or "compare"; None for a file not written by the testbed.
    summary : dict or None
        The summary stored in the ``testbed`` property.
    command : str or None
        The command that reproduces the recording.
    properties : dict
        Every field of the ``testbed`` property (JSON fields decoded, ``_json`` dropped).
    scalars : dict
        ``{entity: (t_s (T,), values (T, k))}`` for every ``Scalars`` entity on ``sim_time``,
        sorted by time; entity paths without the leading "/".
    temporal : dict
        ``{(entity, component): (t_s (T,), values (T, m))}`` for every numeric component on
        ``sim_time`` (e.g. ``("world/bus", "Transform3D:quaternion")``, float32 as stored).
    static : dict
        ``{(entity, component): list}`` of static components (e.g. the document text).
    views : list of dict
        The blueprint's views: ``class`` (e.g. "3D", "TimeSeries"), ``origin``, ``name``.
    """

    path: Path
    application_id: str
    recording_id: str
    kind: str | None
    summary: dict | None
    command: str | None
    properties: dict
    scalars: dict
    temporal: dict
    static: dict
    views: list

    @property
    def entities(self) -> set[str]:
        return {e for e, _ in self.temporal} | {e for e, _ in self.static}

    @property
    def time_range_s(self) -> tuple[float, float] | None:
        ts = [t for t, _ in self.temporal.values() if len(t)]
        return (min(t[0] for t in ts), max(t[-1] for t in ts)) if ts else None


def read_recording(path) -> Recording:
    """Read a whole ``.rrd`` file (recording and blueprint stores).

    Raises
    ------
    FileNotFoundError
        No such file.
    ValueError
        Not a Rerun recording, corrupt, or truncated (no footer: the writer did not finish).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such recording file")
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            reader = RrdReader(path)
            recordings, blueprints = reader.recordings(), reader.blueprints()
        if any("no footer" in str(w.message) for w in caught):
            raise ValueError(f"{path} is truncated (no footer): the writer did not finish; record it again")
        if not recordings:
            raise ValueError(f"{path} holds no recording")
        store = recordings[0]
        chunks = [c.to_record_batch() for c in reader.stream(store=store)]
        bp_chunks = [c.to_record_batch() for c in reader.stream(store=blueprints[0])] if blueprints else []
    except RuntimeError as e:
        raise ValueError(f"{path} is not a readable Rerun recording: {str(e).splitlines()[0]}") from None

    temporal_parts: dict = {}
    static: dict = {}
    props: dict = {}
    for rb in chunks:
        entity = rb.schema.metadata[b"rerun:entity_path"].decode().lstrip("/")
        data = [f for f in rb.schema if (f.metadata or {}).get(b"rerun:kind") == b"data"]
        if entity == f"__properties/{PROPERTY}":
            props = {f.name: rb.column(f.name).to_pylist()[0][0] for f in data}
            continue
        if TIMELINE not in rb.schema.names:
            for f in data:
                static[(entity, f.name)] = rb.column(f.name).to_pylist()
            continue
        t_s = rb.column(TIMELINE).cast(pa.int64()).to_numpy() * 1e-9
        for f in data:
            col = rb.column(f.name)
            valid = col.is_valid().to_numpy(zero_copy_only=False)
            flat = col.filter(pa.array(valid))
            while pa.types.is_list(flat.type) or pa.types.is_fixed_size_list(flat.type):
                flat = flat.flatten()
            if not (pa.types.is_floating(flat.type) or pa.types.is_integer(flat.type)):
                continue
            temporal_parts.setdefault((entity, f.name), []).append(
                (t_s[valid], flat.to_numpy(zero_copy_only=False).reshape(int(valid.sum()), -1)))
    temporal = {}
    for key, parts in temporal_parts.items():
        t_s = np.concatenate([p[0] for p in parts])
        order = np.argsort(t_s, kind="stable")
        temporal[key] = (t_s[order], np.concatenate([p[1] for p in parts])[order])
    scalars = {e: v for (e, c), v in temporal.items() if c == "Scalars:scalars"}

    views = []
    for rb in bp_chunks:
        entity = rb.schema.metadata[b"rerun:entity_path"].decode()
        if entity.startswith("/view/") and "ViewBlueprint:class_identifier" in rb.schema.names:
            get = {n: rb.column(n).to_pylist()[-1] for n in rb.schema.names if n.startswith("ViewBlueprint:")}
            views.append({"class": get["ViewBlueprint:class_identifier"][0],
                          "origin": (get.get("ViewBlueprint:space_origin") or ["/"])[0].lstrip("/"),
                          "name": (get.get("ViewBlueprint:display_name") or [None])[0]})

    decoded = {k.removesuffix("_json"): json.loads(v) if k.endswith("_json") else v for k, v in props.items()}
    return Recording(path=path, application_id=store.application_id, recording_id=store.recording_id,
                     kind=decoded.get("kind"), summary=decoded.get("summary"), command=decoded.get("command"),
                     properties=decoded, scalars=scalars, temporal=temporal, static=static, views=views)


def describe(rec: Recording) -> str:
    """A few lines about a recording for ``testbed info``."""
    size_mib = rec.path.stat().st_size / 2**20
    span = rec.time_range_s
    span_txt = f"{span[0]:g} .. {span[1]:g} s of {TIMELINE}" if span else "no time series"
    head = [f"{rec.path}: {rec.kind or 'not a testbed'} recording ({rec.application_id}), "
            f"{size_mib:.2f} MiB, {len(rec.entities)} entities, {len(rec.views)} views in the blueprint"]
    s = rec.summary
    if rec.kind == "run":
        samples = len(rec.scalars["telemetry/nu"][0]) if "telemetry/nu" in rec.scalars else 0
        head += [
            f"  scenario {s['scenario']} on {s['plant']}, seed {s['seed']}, status {s['status']}",
            f"  simulated {s['completed_s']:g} s of {s['duration_s']:g} s ({samples} samples, {span_txt})",
            f"  final |theta_hat - theta|     {s['param_error_norm']:.4g}",
            "  final axis errors [deg]       " + ", ".join(f"{a:.3g}" for a in s["axis_error_deg"]),
            f"  final |h_hat - h| [N m s]     {s['momentum_error_norm']:.3g}",
        ]
        if s["trace_P"] is not None:
            head.append(f"  final trace P, max 1-sigma    {s['trace_P']:.3g}, {s['max_sigma']:.3g}")
    elif rec.kind == "crosscheck":
        head.append(f"  {span_txt}")
        head += [f"  {start}: passes {v['passes']}, max omega err {v['max_omega_err']:.3e} rad/s, "
                 f"max nu err {v['max_nu_err']:.3e} rad/s, attitude err {v['max_attitude_err']:.3e} rad"
                 for start, v in s.items()]
    elif rec.kind == "compare":
        head += [f"  {label}: {v['scenario']} on {v['plant']}, seed {v['seed']}, final |theta_hat - theta| "
                 f"{v['param_error_norm']:.4g}" for label, v in s.items()]
    else:
        head.append(f"  {span_txt}")
    if rec.command:
        head.append(f"  reproduce: {rec.command}")
    return "\n".join(head)


def viewer_command(paths, web: bool = False, web_port: int = 9090,
                   grpc_port: int = 9876) -> tuple[list[str], str | None]:
    """The command line of the Rerun viewer shipped in the ``rerun-sdk`` wheel, and the URL with ``web``.

    Every file is read first, so a missing or corrupt one is refused before a viewer starts.

    Raises
    ------
    FileNotFoundError, ValueError
        As :func:`read_recording`.
    """
    for p in paths:
        read_recording(p)
    argv = [sys.executable, "-m", "rerun_cli", *(str(p) for p in paths)]
    if not web:
        return argv, None
    argv += ["--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(web_port), "--port", str(grpc_port)]
    proxy = quote(f"rerun+http://127.0.0.1:{grpc_port}/proxy", safe="")
    return argv, f"http://127.0.0.1:{web_port}/?url={proxy}"
