"""MuJoCo truth against the analytic twin under the same wheel command.

Both plants receive, every ``command_dt`` seconds, the zero-order-hold command
``nu_dot = D(t_k) - Gamma(theta_hat_0) n(t_k)`` with the paper's nominal ``D``, a fixed
excitation ``n`` and an *estimate* of the axes in ``Gamma`` (so the excitation does move the
bus): the paper's initial estimate for the paper's four axes, otherwise every true axis
tilted by about 3 degrees. Two starts: from rest (H = 0, the paper's case) and from a tumble
with spinning wheels (H != 0). Any spacecraft with n >= 4 wheels, an MJCF one included
(``testbed crosscheck --model FILE.xml``), meets the same targets.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from estimators.regressor import spin_inertia_scale
from testbed.physics.nominal import paper_nominal, test_excitation
from testbed.geometry import axes_from_rows, nullspace_projector, quat_angle
from testbed.physics.analytic_plant import AnalyticPlant
from testbed.physics.mujoco_plant import MujocoPlant
from testbed.config.spacecraft import PAPER, PAPER_AXES, PAPER_AXES_ESTIMATE_0, SpacecraftConfig
from testbed.geometry import unit_axes

STARTS = {
    "rest": {"omega_BN_B": None, "nu": None},
    # wheel rates repeat for more than four wheels
    "tumble": {"omega_BN_B": [0.01, -0.02, 0.015], "nu": [20.0, -30.0, 40.0, 10.0]},
}

#: Acceptance targets over the run.
TARGETS = {
    "max_omega_err_rel": 1e-6,  # max |omega_mj - omega_an| / max |omega|
    "max_nu_err": 1e-6,  # [rad/s]
    "max_attitude_err": 1e-6,  # [rad]
    "momentum_drift_rel_tumble": 1e-10,
}


@dataclass
class CrosscheckTrace:
    """Sampled traces of one start, at the command instants t_k (k = 0..N)."""

    t: np.ndarray  # (N+1,) [s]
    omega_mj: np.ndarray  # (N+1, 3) [rad/s]
    omega_an: np.ndarray
    nu_mj: np.ndarray  # (N+1, n) [rad/s]
    nu_an: np.ndarray
    attitude_err: np.ndarray  # (N+1,) [rad]
    H_N_mj: np.ndarray  # (N+1, 3) [N m s]


def run_start(start: str, duration: float, cfg: SpacecraftConfig = PAPER, command_dt: float = 1.0,
              progress: Callable[[int, int], None] | None = None) -> tuple[dict, CrosscheckTrace]:
    """Drive both plants from ``start`` for ``duration`` seconds; return summary and traces.
    ``progress(k, N)`` is called after each of the N commands."""
    if start not in STARTS:
        raise ValueError(f"unknown start {start!r}; choose from {sorted(STARTS)}")
    if not np.isfinite(duration) or duration <= 0:
        raise ValueError(f"duration must be a positive number of seconds, got {duration}")
    n = cfg.n_wheels
    gamma = nullspace_projector(crosscheck_estimate(cfg), spin_inertia_scale(cfg.I_w)[1])
    truth, twin = MujocoPlant(cfg), AnalyticPlant(cfg)
    omega0, nu0 = STARTS[start]["omega_BN_B"], STARTS[start]["nu"]
    nu0 = None if nu0 is None else np.resize(nu0, n)
    states = [(truth.reset(omega0, nu0), twin.reset(omega0, nu0))]
    wall = {"mujoco": 0.0, "analytic": 0.0}
    n_cmd = int(np.ceil(duration / command_dt - 1e-9))
    for k in range(n_cmd):
        t = k * command_dt
        h = min(command_dt, duration - t)
        u = paper_nominal(t, n) - gamma @ test_excitation(t, n)
        t0 = time.perf_counter()
        s_mj = truth.step(u, h)
        t1 = time.perf_counter()
        s_an = twin.step(u, h)
        wall["mujoco"] += t1 - t0
        wall["analytic"] += time.perf_counter() - t1
        states.append((s_mj, s_an))
        if progress is not None:
            progress(k + 1, n_cmd)

    mj, an = zip(*states)
    tr = CrosscheckTrace(
        t=np.array([s.t for s in mj]),
        omega_mj=np.array([s.omega_BN_B for s in mj]), omega_an=np.array([s.omega_BN_B for s in an]),
        nu_mj=np.array([s.nu for s in mj]), nu_an=np.array([s.nu for s in an]),
        attitude_err=np.array([quat_angle(a.q_BN, b.q_BN) for a, b in states]),
        H_N_mj=np.array([s.H_N for s in mj]),
    )
    H0 = tr.H_N_mj[0]
    drift = np.linalg.norm(tr.H_N_mj - H0, axis=1).max()
    scale = np.linalg.norm(H0) if np.linalg.norm(H0) > 0 else cfg.I_w_array.max() * np.abs(tr.nu_mj).max()
    max_omega = float(np.linalg.norm(tr.omega_mj, axis=1).max())
    summary = {
        "duration_s": float(duration),
        "max_omega_err": float(np.linalg.norm(tr.omega_mj - tr.omega_an, axis=1).max()),
        "max_omega": max_omega,
        "max_nu_err": float(np.abs(tr.nu_mj - tr.nu_an).max()),
        "max_attitude_err": float(tr.attitude_err.max()),
        "momentum_drift_rel": float(drift / scale),
        "H0_norm": float(np.linalg.norm(H0)),
        "max_drive_accel_err": truth.drive_error_max_,
        "mujoco_wall_s": wall["mujoco"],
        "analytic_wall_s": wall["analytic"],
    }
    summary["passes"] = passes(start, summary)
    return summary, tr


def crosscheck_estimate(cfg: SpacecraftConfig) -> np.ndarray:
    """The axes (3, n) in the cross-check's ``Gamma``: the paper's initial estimate for the paper's
    axes, otherwise each true axis ``a_i`` moved by 0.05 towards the bus axis ``e_(i mod 3)`` (about 3 deg)."""
    if cfg.n_wheels == 4 and np.array_equal(np.array(cfg.spin_axes_B, dtype=float), np.array(PAPER_AXES)):
        return axes_from_rows(PAPER_AXES_ESTIMATE_0)
    return unit_axes(cfg.G_B + 0.05 * np.eye(3)[:, np.arange(cfg.n_wheels) % 3])


def passes(start: str, s: dict) -> bool:
    """Whether one start's summary meets every target in :data:`TARGETS`."""
    ok = (s["max_omega_err"] <= TARGETS["max_omega_err_rel"] * s["max_omega"]
          and s["max_nu_err"] <= TARGETS["max_nu_err"]
          and s["max_attitude_err"] <= TARGETS["max_attitude_err"])
    if start == "tumble":
        ok = ok and s["momentum_drift_rel"] <= TARGETS["momentum_drift_rel_tumble"]
    return bool(ok)


def run_crosscheck(duration: float, cfg: SpacecraftConfig = PAPER,
                   progress: Callable[[int, int], None] | None = None) -> tuple[dict, dict]:
    """Both starts: ``({start: summary}, {start: trace})``; ``progress(k, N)`` over both."""

    def start_progress(i):
        return None if progress is None else lambda k, n: progress(i * n + k, len(STARTS) * n)

    results = {s: run_start(s, duration, cfg, progress=start_progress(i)) for i, s in enumerate(STARTS)}
    return {s: r[0] for s, r in results.items()}, {s: r[1] for s, r in results.items()}
