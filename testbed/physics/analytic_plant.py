"""Analytic twin: the paper's eqs. (1)-(3) and attitude kinematics, integrated with DOP853.

State ``x = [omega_BN_B (3), nu (n), q_BN (4)]``. With ``A = G_B diag(I_w)`` (the paper's
``J_alpha = I_w G_B`` for one spin inertia), ``h = A nu`` and the commanded ``nu_dot``:

    nu_dot    = u                                               (eq. 5, as commanded)
    omega_dot = -J^-1 [ omega x (J omega + h) + A u - tau_B ]   (eqs. 2-3)
    q_dot     = 1/2 q (x) [0, omega]

``tau_B(t, C(q))`` is the external torque of an orbit (:mod:`testbed.physics.environment`;
zero in the vacuum), evaluated at the integrator's own stages. This shares no code with the
MuJoCo plant beyond the configuration and that torque.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from testbed.geometry import quat_mul, quat_to_dcm
from testbed.physics.environment import Environment
from testbed.physics.plant import PlantState, initial_state
from testbed.config.spacecraft import SpacecraftConfig

RTOL = 1e-12
ATOL = 1e-14


class AnalyticPlant:
    """Twin of :class:`testbed.physics.mujoco_plant.MujocoPlant` behind the same interface."""

    engine = "analytic"
    dt = None  # DOP853 chooses its own steps

    def __init__(self, cfg: SpacecraftConfig, rtol: float = RTOL, atol: float = ATOL,
                 environment: Environment | None = None):
        self.cfg = cfg
        self.environment = environment
        self.rtol, self.atol = rtol, atol
        self._J = cfg.J_B_array
        self._J_inv = np.linalg.inv(self._J)
        self.G_B = cfg.G_B
        self._A = self.G_B * cfg.I_w_array  # J_alpha(theta), eq. (3), column i = I_wi a_i
        # The twin applies every command exactly and models no limits (the paper's plant).
        self.last_drive_error_ = self.drive_error_max_ = 0.0
        self.clipped_commands_ = 0
        self.reset()

    def reset(self, omega_BN_B=None, nu=None, q_BN=None) -> PlantState:
        omega, nu, q = initial_state(self.cfg, omega_BN_B, nu, q_BN)
        self._t = 0.0
        self._x = np.concatenate([omega, nu, q])
        return self.state

    def _rhs(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        n = self.cfg.n_wheels
        omega, nu, q = x[:3], x[3:3 + n], x[3 + n:]
        H_B = self._J @ omega + self._A @ nu
        if self.environment is None:
            omega_dot = -self._J_inv @ (np.cross(omega, H_B) + self._A @ u)
        else:
            tau_B = self.environment.torque_B(t, quat_to_dcm(q / np.linalg.norm(q)))
            omega_dot = -self._J_inv @ (np.cross(omega, H_B) + self._A @ u - tau_B)
        q_dot = 0.5 * quat_mul(q, np.concatenate([[0.0], omega]))
        return np.concatenate([omega_dot, u, q_dot])

    def step(self, nu_dot_cmd, duration: float) -> PlantState:
        u = np.asarray(nu_dot_cmd, dtype=float)
        if u.shape != (self.cfg.n_wheels,) or not np.all(np.isfinite(u)):
            raise ValueError(f"wheel command must be {self.cfg.n_wheels} finite numbers, got {u}")
        if not np.isfinite(duration) or duration <= 0:
            raise ValueError(f"duration must be positive and finite, got {duration}")
        sol = solve_ivp(self._rhs, (self._t, self._t + duration), self._x, method="DOP853",
                        rtol=self.rtol, atol=self.atol, args=(u,))
        if not sol.success:
            raise RuntimeError(f"analytic plant integration failed: {sol.message}")
        x = sol.y[:, -1]
        n = self.cfg.n_wheels
        x[3 + n:] /= np.linalg.norm(x[3 + n:])
        self._x = x
        self._t += duration
        return self.state

    @property
    def state(self) -> PlantState:
        n = self.cfg.n_wheels
        omega, nu, q = self._x[:3].copy(), self._x[3:3 + n].copy(), self._x[3 + n:].copy()
        H_N = quat_to_dcm(q) @ (self._J @ omega + self._A @ nu)
        return PlantState(self._t, omega, nu, q, H_N)
