"""The external torque on the bus in orbit, as every truth engine applies it.

``tau_B(t, C_BN) = tau_gg + C_BN^T tau_res_N + tau_res_B + w(t)``:

* ``tau_gg = 3 mu / r^5 r_B x (J r_B)``, ``r_B = C_BN^T r_N(t)`` on the circular orbit
  (:mod:`estimators.gravity_gradient`; derivation in docs/truth-model.md), J the truth's locked
  inertia: MuJoCo's uniform gravity has no gradient, so the torque is added explicitly;
* the constant residual torques of ``[environment]``, in N and in B;
* ``w(t)``, a random walk in B of intensity ``residual_torque_walk`` [N m / sqrt(s)]: knots every
  :data:`WALK_KNOT_S` seconds with independent Gaussian increments of variance
  ``walk^2 WALK_KNOT_S`` per axis, joined linearly. So it is a continuous function of time,
  the same for every engine (an RK4 step inside one knot interval integrates it exactly,
  and the twin's adaptive integrator meets its tolerances across the kinks), and seeded:
  the knots are drawn from their own stream of the run's seed, in blocks, in order, so a
  run's sensor noise is untouched and the same seed gives the same walk.
"""

from __future__ import annotations

import numpy as np

from estimators.gravity_gradient import CircularOrbit, gravity_gradient_torque_B
from testbed.config.environment import EnvironmentConfig, OrbitConfig

WALK_KNOT_S = 1.0  # [s] spacing of the random walk's knots
_WALK_BLOCK = 4096  # knots drawn at a time
_WALK_STREAM = 23  # the walk's stream of the run's seed (numpy SeedSequence entropy [seed, 23])


class Environment:
    """The torque of ``orbit`` and ``environment`` on a bus of locked inertia ``J_B`` [kg m^2].

    Parameters
    ----------
    orbit : OrbitConfig or None (None: no gravity gradient)
    environment : EnvironmentConfig
    J_B : (3, 3) [kg m^2] the truth's locked inertia
    seed : int, the run's seed (for the walk)
    """

    def __init__(self, orbit: OrbitConfig | None, environment: EnvironmentConfig, J_B: np.ndarray, seed: int = 0):
        self.config = environment
        self.orbit: CircularOrbit | None = None
        if orbit is not None and environment.gravity_gradient:
            self.orbit = orbit.circular_orbit
        self.J_B = np.array(J_B, dtype=float)
        self._tau_N = np.array(environment.residual_torque_N, dtype=float)
        self._tau_B = np.array(environment.residual_torque_B, dtype=float)
        self._walk = float(environment.residual_torque_walk)
        self._rng = np.random.default_rng([int(seed), _WALK_STREAM])
        self._knots = np.zeros((1, 3))  # w(0) = 0

    def walk_B(self, t: float) -> np.ndarray:
        """The random-walk torque ``w(t)`` (3,) [N m] in B (zero without a walk)."""
        if self._walk == 0.0:
            return np.zeros(3)
        s = max(float(t), 0.0) / WALK_KNOT_S
        i = int(s)
        while i + 1 >= len(self._knots):
            steps = self._rng.standard_normal((_WALK_BLOCK, 3)) * (self._walk * np.sqrt(WALK_KNOT_S))
            self._knots = np.vstack([self._knots, self._knots[-1] + np.cumsum(steps, axis=0)])
        f = s - i
        return (1.0 - f) * self._knots[i] + f * self._knots[i + 1]

    def residual_B(self, t: float, C_BN: np.ndarray) -> np.ndarray:
        """The residual torque (3,) [N m] in B: constants and walk, no gravity gradient."""
        return C_BN.T @ self._tau_N + self._tau_B + self.walk_B(t)

    def gravity_gradient_B(self, t: float, C_BN: np.ndarray) -> np.ndarray:
        """The gravity-gradient torque (3,) [N m] in B (zero without an orbit)."""
        if self.orbit is None:
            return np.zeros(3)
        return gravity_gradient_torque_B(C_BN.T @ self.orbit.position_N(t), self.J_B, self.orbit.mu)

    def torque_B(self, t: float, C_BN: np.ndarray) -> np.ndarray:
        """The whole external torque (3,) [N m] in B at ``t`` [s], attitude ``C_BN`` (``v_N = C_BN v_B``)."""
        return self.gravity_gradient_B(t, C_BN) + self.residual_B(t, C_BN)


def make_environment(orbit: OrbitConfig | None, environment: EnvironmentConfig | None, J_B: np.ndarray,
                     seed: int = 0) -> Environment | None:
    """The :class:`Environment` of a scenario's ``[orbit]``/``[environment]``, None in the vacuum."""
    return None if environment is None else Environment(orbit, environment, J_B, seed)
