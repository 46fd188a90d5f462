"""Rerun recordings of runs, cross-checks and comparisons.

Every recording lives on the timeline ``sim_time`` (a duration, seconds of simulated time;
:mod:`testbed.recording.streams`) and carries a recording property ``testbed`` (``kind``, the
summary as JSON, the command that reproduces it) that ``testbed info`` reads without a viewer, a static markdown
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
``world/bus/h_B``               wheel momentum h_B = sum I_wi nu_i a_i (eq. 4) [arrow]
``world/bus/J_omega_B``         bus momentum J omega [arrow]; with H = 0 it cancels h_B
``telemetry/omega_BN_B``        bus rate [rad/s], x y z
``telemetry/nu``                wheel rates [rad/s], one line per wheel
``telemetry/H_N``               total momentum in N [N m s] (constant: no external torque)
``telemetry/H_N_drift``         |H_N(t) - H_N(0)| in the unit its legend names ("1e-15 N m s"):
                                the plot of the momentum (round-off reads as numbers there)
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
``sensors/omega_BN_B``          what the flight computer saw (``testbed export`` reads these, no
``sensors/nu``                  view shows them): the measured bus rate and wheel rates
``sensors/q_BN``                [rad/s], the measured attitude (wxyz), NaN where lost;
``sensors/lost``                1 where the sample was lost;
``commands/nu_dot_cmd``         the commanded relative wheel accelerations [rad/s^2], held
                                on [t_k, t_k+1)
``orbit/...``                   in orbit only: ``environment_torque_B`` [N m], ``H_N_true`` and
                                ``H_N_predicted`` (the filter's) [N m s] and their difference,
                                ``residual_torque_x|y|z`` [N m]: true, estimated and its 3-sigma band
``run/metadata``                the markdown document: configuration, seed, versions,
                                git revision, reproducing command, final summary

Momentum arrows are drawn at :data:`MOMENTUM_DISPLAY_M_PER_NMS` metres per N m s (the spin
axes are unit arrows). Every arrow entity also holds a ``Points3D`` at the arrow tips that
carries the labels: the arrows all start at the bus centre, where their own labels would
pile up. Per-wheel series share one colour per wheel (:func:`~testbed.recording.streams.wheel_colors`),
the components of a wheel's axis in darker shades of it. The blueprint puts the 3D view and the document on the left,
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
duration, then the plant, then a counter appended where that is not unique
(:func:`run_labels`). A combined file was chosen
over runs that share an application id because it overlays the curves in one plot (the
question a GNC engineer asks: does case 3 converge faster than case 2?), is one file to
hand on, and keeps each run's own layout intact. Opening several run recordings at once
(``testbed view A.rrd B.rrd``) also works: they share the run layout and the viewer
switches between them.
"""


from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import rerun as rr
from scipy.spatial.transform import Rotation

from testbed.control.payoff import ARCSEC
from testbed.outputs import check_not_input, write_bytes_atomic
from testbed.recording.blueprints import compare_blueprint, crosscheck_blueprint, run_blueprint
from testbed.recording.documents import compare_document, crosscheck_document, plain, run_document
from testbed.recording.read import read_recording
from testbed.recording.streams import (APP_COMPARE, APP_CROSSCHECK, APP_RUN, BLUE, BUS_HALF_SIZE_M, GREEN, GREY,
                                       MOMENTUM_DISPLAY_M_PER_NMS, ORANGE, PALETTE, PURPLE, TIP_RADIUS_M, WHITE,
                                       XYZ_COLORS, axis_component_colors, close_stream, index_colors, open_stream,
                                       readable_scale, send_scalars, time_columns, wheel_colors)

MIN_LABELLED_ARROW_M = 0.05  # a momentum arrow shorter than this over the whole run carries no label


def write_run_recording(result, scn, path, command: str) -> Path:
    """Write one identification run as a Rerun recording, atomically (:mod:`testbed.outputs`).

    Parameters
    ----------
    result : testbed.run.loop.RunResult
        Summary and series of the run; a stopped run (``summary.status`` not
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
    return write_bytes_atomic(path, run_recording_bytes(result, scn, command))


def run_recording_bytes(result, scn, command: str) -> bytes:
    """The ``.rrd`` bytes :func:`write_run_recording` writes (for a caller that writes them
    together with other files, e.g. the summary JSON beside them)."""
    S, s = result.series, result.summary
    sc = scn.spacecraft
    t_s = S.t
    n_w = sc.n_wheels
    A_true = S.theta_true.reshape(n_w, 3)  # rows a_i
    J_B = sc.J_B_array
    h_B = (S.nu * sc.I_w_array) @ A_true  # eq. (4)
    J_omega_B = S.omega_BN_B @ J_B.T
    H_N = Rotation.from_quat(S.q_BN, scalar_first=True).apply(h_B + J_omega_B)  # eq. (1) in N
    t_cmd_s, n_cmd = t_s[: len(S.n)], S.n
    wheels = [f"{i + 1}" for i in range(n_w)]
    drift_N_m_s = np.linalg.norm(H_N - H_N[0], axis=1)
    drift_scale, drift_unit = readable_scale(drift_N_m_s, "N m s")

    plots = [  # (entity, times, values, legend names, colours, step interpolation)
        ("telemetry/omega_BN_B", t_s, S.omega_BN_B, ["ω_x", "ω_y", "ω_z"], XYZ_COLORS, False),
        ("telemetry/nu", t_s, S.nu, [f"ν_{w}" for w in wheels], wheel_colors(n_w), False),
        ("telemetry/H_N", t_s, H_N, ["H_x", "H_y", "H_z"], XYZ_COLORS, False),
        ("telemetry/H_N_drift", t_s, drift_N_m_s / drift_scale, [f"|H_N − H_N(0)| [{drift_unit}]"], None, False),
        ("excitation/n", t_cmd_s, n_cmd, [f"n_{w}" for w in wheels], wheel_colors(n_w), True),
        ("excitation/n_norm", t_cmd_s, np.linalg.norm(n_cmd, axis=1), ["|n|"], None, True),
        ("excitation/rho", t_cmd_s, S.rho, ["ρ"], None, True),
        ("estimate/theta_error", t_s, S.theta_error, [f"a{w}{c}" for w in wheels for c in "xyz"],
         axis_component_colors(n_w), False),
        ("estimate/theta_error_norm", t_s, np.linalg.norm(S.theta_error, axis=1), ["|θ̂ − θ|"], None, False),
        ("estimate/axis_error_deg", t_s, S.axis_error_deg, [f"a{w}" for w in wheels], wheel_colors(n_w), False),
        ("estimate/trace_P", t_s, S.trace_P, ["trace P"], None, False),
        ("estimate/max_sigma", t_s, S.max_sigma, ["max 1σ"], None, False),
        ("estimate/h_error", t_s, S.h_error, ["x", "y", "z"], XYZ_COLORS, False),
        ("estimate/gram_eig", t_s, S.gram_eig, [f"g{i + 1}" for i in range(n_w)], index_colors(n_w), False),
        ("estimate/info_min_eig", t_s, S.info_min_eig, [f"λ{i + 1}" for i in range(n_w)], index_colors(n_w), False),
        ("control/pointing_error_arcsec", t_s, S.pointing_error * ARCSEC, ["pointing error"], None, False),
        ("control/torque_B", t_cmd_s, S.control_torque_B, ["L_x", "L_y", "L_z"], XYZ_COLORS, True),
        ("health/drive_accel_error", t_cmd_s, S.drive_error, ["|ν̇ achieved − commanded|"], None, True),
        ("health/planner_fallback", t_cmd_s, S.planner_fallback.astype(float), ["n = 0 fallback"], None, True),
        ("health/covariance_repaired", t_s, S.covariance_repaired.astype(float), ["P repaired"], None, True),
        *in_orbit_plots(S, t_s),
    ]
    # Leave out what the run does not have (no covariance, no rho, no controller, no command yet).
    plots = [p for p in plots if len(p[1]) and np.isfinite(p[2]).any()]
    logged = {p[0] for p in plots}

    rec, stream = open_stream(APP_RUN, f"{s.scenario} seed {s.seed} ({s.plant})", run_blueprint(logged, t_s[-1], drift_unit),
                kind="run", summary=s.to_dict(), command=command, extra={"scenario": plain(dataclasses.asdict(scn))})
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log("world/bus", rr.TransformAxes3D(axis_length=0.6), static=True)
    rec.log("world/bus/box", rr.Boxes3D(half_sizes=[BUS_HALF_SIZE_M] * 3, colors=[GREY], fill_mode="MajorWireframe"),
            static=True)
    # Labels sit on points at the arrow tips: the arrows all start at the bus centre, where their own
    # labels would pile up.
    rec.log("world/bus/axes_true", rr.Arrows3D(vectors=A_true, colors=[GREEN]),
            rr.Points3D(A_true, colors=[GREEN], radii=[TIP_RADIUS_M], labels=[f"a{w}" for w in wheels]), static=True)
    time_cols = time_columns(t_s)
    rec.send_columns("world/bus", indexes=time_cols,
                     columns=rr.Transform3D.columns(quaternion=S.q_BN[:, [1, 2, 3, 0]]))  # wxyz -> xyzw
    _send_labelled_arrows(rec, "world/bus/axes_estimated", time_cols, S.theta_hat.reshape(len(t_s), n_w, 3), ORANGE,
                          [f"â{w}" for w in wheels])
    # Short labels (the document gives the scale and colours), and none on an arrow too short to
    # see (H_N from rest): its label would sit on the bus centre, over the others.
    scale = MOMENTUM_DISPLAY_M_PER_NMS
    for entity, vectors, color, label in (("world/bus/h_B", h_B, BLUE, "h"), ("world/bus/J_omega_B", J_omega_B,
                                                                              PURPLE, "Jω"), ("world/H_N", H_N, WHITE, "H")):
        visible = scale * np.abs(vectors).max(initial=0.0) >= MIN_LABELLED_ARROW_M
        _send_labelled_arrows(rec, entity, time_cols, scale * vectors[:, None, :], color, [label] if visible else None)
    for entity, times, values, names, colors, step in plots:
        send_scalars(rec, entity, times, values, names, colors=colors, step=step)
    for entity, times, values, names in sensor_telemetry(S, n_w):
        if len(times):
            send_scalars(rec, entity, times, values, names)
    rec.log("run/metadata", rr.TextDocument(run_document(result, scn, command), media_type=rr.MediaType.MARKDOWN),
            static=True)
    return close_stream(rec, stream)


def in_orbit_plots(S, t_s: np.ndarray) -> list[tuple]:
    """The in-orbit entities of a run (none in the vacuum): the environment torque, the true and the
    filter's total momentum, and per axis the residual torque, true, estimated and its 3-sigma band."""
    if S.H_N_true is None:
        return []
    xyz = ["x", "y", "z"]
    plots = [("orbit/environment_torque_B", t_s, S.environment_torque_B, [f"τ_{c}" for c in xyz], XYZ_COLORS, False),
             ("orbit/H_N_true", t_s, S.H_N_true, [f"H_{c}" for c in xyz], XYZ_COLORS, False),
             ("orbit/H_N_predicted", t_s, S.H_N_predicted, [f"Ĥ_{c}" for c in xyz], XYZ_COLORS, False),
             ("orbit/H_N_prediction_error", t_s, S.H_N_predicted - S.H_N_true, [f"Ĥ_{c} − H_{c}" for c in xyz],
              XYZ_COLORS, False)]
    for i, c in enumerate(xyz):
        band = 3.0 * S.residual_torque_sigma[:, i]
        values = np.column_stack([S.residual_torque_true[:, i], S.residual_torque_hat[:, i],
                                  S.residual_torque_hat[:, i] - band, S.residual_torque_hat[:, i] + band])
        plots.append((f"orbit/residual_torque_{c}", t_s, values, [f"d_{c} true", f"d̂_{c}", "−3σ", "+3σ"],
                      [GREEN, ORANGE, GREY, GREY], False))
    return plots


def sensor_telemetry(S, n_w: int) -> list[tuple]:
    """(entity, times [s], values, names) of the flight computer's view of a run's series ``S``:
    the measured samples, the lost flags and the commands (the module docstring)."""
    wheels = [f"{i + 1}" for i in range(n_w)]
    return [("sensors/omega_BN_B", S.t, S.omega_meas_B, ["ω̃_x", "ω̃_y", "ω̃_z"]),
            ("sensors/nu", S.t, S.nu_meas, [f"ν̃_{w}" for w in wheels]),
            ("sensors/q_BN", S.t, S.q_meas_BN, ["q̃_w", "q̃_x", "q̃_y", "q̃_z"]),
            ("sensors/lost", S.t, S.sample_lost.astype(float), ["lost"]),
            ("commands/nu_dot_cmd", S.t[: len(S.nu_dot_cmd)], S.nu_dot_cmd, [f"ν̇_cmd,{w}" for w in wheels])]


def _send_labelled_arrows(rec, entity: str, time_cols: list, vectors: np.ndarray, color, labels) -> None:
    """Arrows from the origin, ``vectors`` (T, m, 3) [m], and their ``labels`` (m strings, or None)
    on points at the tips."""
    T, m, _ = vectors.shape
    flat = vectors.reshape(-1, 3)
    rec.send_columns(entity, indexes=time_cols, columns=[*rr.Arrows3D.columns(vectors=flat).partition([m] * T),
                                                         *rr.Points3D.columns(positions=flat).partition([m] * T)])
    rec.log(entity, rr.Arrows3D.from_fields(colors=[color]),
            rr.Points3D.from_fields(colors=[color], radii=[TIP_RADIUS_M], labels=labels), static=True)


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

    rec, stream = open_stream(APP_CROSSCHECK, "cross-check MuJoCo vs analytic", crosscheck_blueprint(list(traces), max(tr.t[-1] for tr in traces.values())),
                kind="crosscheck", summary=summaries, command=command)
    for start, tr in traces.items():
        wheels = [f"{i + 1}" for i in range(tr.nu_mj.shape[1])]
        for quantity, mj, an, names, colors in (("omega_BN_B", tr.omega_mj, tr.omega_an, ["ω_x", "ω_y", "ω_z"],
                                                 XYZ_COLORS),
                                                ("nu", tr.nu_mj, tr.nu_an, [f"ν_{w}" for w in wheels],
                                                 wheel_colors(len(wheels)))):
            for plant, values, width in (("mujoco", mj, 3.0), ("analytic", an, 1.0)):
                send_scalars(rec, f"{start}/{quantity}/{plant}", tr.t, values, [f"{n} {plant}" for n in names],
                              colors=colors, widths=[width] * len(names))
            send_scalars(rec, f"{start}/error/{quantity}", tr.t, mj - an, [f"Δ{n}" for n in names], colors=colors)
        send_scalars(rec, f"{start}/error/attitude_rad", tr.t, tr.attitude_err, ["attitude error [rad]"])
        send_scalars(rec, f"{start}/error/momentum_drift", tr.t, np.linalg.norm(tr.H_N_mj - tr.H_N_mj[0], axis=1),
                      ["|H_N − H_N(0)| [N m s]"])
    doc = crosscheck_document(summaries, TARGETS, command)
    rec.log("crosscheck/metadata", rr.TextDocument(doc, media_type=rr.MediaType.MARKDOWN), static=True)
    return write_bytes_atomic(path, close_stream(rec, stream))


#: compare entity -> (run entity it comes from, reduction over the components of a sample)
COMPARED = {
    "param_error_norm": ("estimate/theta_error", lambda v: np.linalg.norm(v, axis=1)),
    "max_axis_error_deg": ("estimate/axis_error_deg", lambda v: v.max(axis=1)),
    "excitation_norm": ("excitation/n", lambda v: np.linalg.norm(v, axis=1)),
    "trace_P": ("estimate/trace_P", lambda v: v[:, 0]),
    "h_error_norm": ("estimate/h_error", lambda v: np.linalg.norm(v, axis=1)),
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
        Fewer than one input, an unreadable input, one that is not a run recording, or an
        output that is one of the inputs.
    """
    if not paths:
        raise ValueError("compare needs at least one run recording")
    check_not_input(out, paths)
    runs = [read_recording(p) for p in paths]
    for p, r in zip(paths, runs):
        if r.kind != "run":
            raise ValueError(f"{p} is a {r.kind or 'non-testbed'} recording; compare takes `testbed run` recordings")
    labels = run_labels([r.summary for r in runs])
    present = [q for q, (src, _) in COMPARED.items() if any(src in r.scalars for r in runs)]
    rec, stream = open_stream(APP_COMPARE, "compare " + " ".join(labels), compare_blueprint(present, max(r.time_range_s[1] for r in runs)),
                kind="compare", summary={label: r.summary for label, r in zip(labels, runs)}, command=command)
    for i, (label, r) in enumerate(zip(labels, runs)):
        color = [PALETTE[i % len(PALETTE)]]
        for quantity, (source, reduce) in COMPARED.items():
            if source in r.scalars:
                t_s, values = r.scalars[source]
                send_scalars(rec, f"compare/{quantity}/{label}", t_s, reduce(values), [label], colors=color)
    doc = compare_document(labels, runs, paths, command)
    rec.log("compare/metadata", rr.TextDocument(doc, media_type=rr.MediaType.MARKDOWN), static=True)
    return write_bytes_atomic(out, close_stream(rec, stream))


def run_labels(summaries: list[dict]) -> list[str]:
    """``<scenario>-seed<N>``; add the duration, then the plant, then a counter, where needed to be unique."""
    labels = [f"{s['scenario']}-seed{s['seed']}" for s in summaries]
    for suffix in (lambda s: f"{s['duration_s']:g}s", lambda s: s["plant"]):
        if len(set(labels)) < len(labels):
            labels = [f"{lab}-{suffix(s)}" for lab, s in zip(labels, summaries)]
    seen: dict[str, int] = {}
    out = []
    for lab in labels:
        seen[lab] = seen.get(lab, 0) + 1
        out.append(lab if labels.count(lab) == 1 else f"{lab}-{seen[lab]}")
    return out


def compare_name(paths) -> str:
    """The name of a comparison of the recordings ``paths``: their file names joined by ``_vs_``
    (the first two and a count of the others where that would be long), no folder, no suffix."""
    stems = [Path(p).stem for p in paths]
    name = "_vs_".join(stems)
    return name if len(name) <= 150 or len(stems) <= 2 else "_vs_".join(stems[:2]) + f"_and_{len(stems) - 2}_more"
