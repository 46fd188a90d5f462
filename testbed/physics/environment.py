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

import math

import numpy as np

from estimators.gravity_gradient import CircularOrbit, gravity_gradient_xyz
from testbed.config.environment import EnvironmentConfig, OrbitConfig
from testbed.geometry import dcm_rows

WALK_KNOT_S = 1.0  # [s] spacing of the random walk's knots
_WALK_BLOCK = 4096  # knots drawn at a time
_WALK_STREAM = 23  # the walk's stream of the run's seed (numpy SeedSequence entropy [seed, 23])

Rows = tuple[tuple[float, float, float], ...]  # a 3x3 matrix as Python floats, row by row
Vector = tuple[float, float, float]


class Environment:
    """The torque of ``orbit`` and ``environment`` on a bus of locked inertia ``J_B`` [kg m^2].

    MuJoCo asks for it at every integrator stage, so it is computed on Python floats
    (:meth:`torque_xyz`, :meth:`torque_at_quaternion`) with NumPy's arithmetic operation for
    operation: the array methods return the same bits.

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
        self._J_rows = tuple(tuple(row) for row in self.J_B.tolist())
        self._tau_N = tuple(float(x) for x in environment.residual_torque_N)
        self._tau_B = tuple(float(x) for x in environment.residual_torque_B)
        self._walk = float(environment.residual_torque_walk)
        self._rng = np.random.default_rng([int(seed), _WALK_STREAM])
        self._knots = np.zeros((1, 3))  # w(0) = 0
        self._knot_rows = self._knots.tolist()

    def _draw_knots(self, last: int) -> None:
        """Draw the walk's knots, a block at a time and in order, until knot ``last`` exists."""
        while last >= len(self._knots):
            steps = self._rng.standard_normal((_WALK_BLOCK, 3)) * (self._walk * np.sqrt(WALK_KNOT_S))
            self._knots = np.vstack([self._knots, self._knots[-1] + np.cumsum(steps, axis=0)])
        self._knot_rows = self._knots.tolist()

    def walk_knots_through(self, t: float) -> np.ndarray | None:
        """The walk's knots (k, 3) [N m], C-contiguous, drawn at least one past ``t`` [s] (None
        without a walk): what the compiled stage callback interpolates between."""
        if self._walk == 0.0:
            return None
        last = int(max(t, 0.0) / WALK_KNOT_S) + 2
        if last >= len(self._knots):
            self._draw_knots(last)
        return self._knots

    def stage_constants(self) -> tuple:
        """What the compiled stage callback (:mod:`testbed.physics.stage_kernel`) needs:
        ``(orbit, J, tau_N, tau_B, has_orbit, walk, knot_s)``, ``orbit`` (8,) the orbit's
        ``(r, u0, n, cos i, sin i, cos Omega, sin Omega, mu)`` (zeros without one), ``J`` (9,) row by row."""
        orbit = np.zeros(8) if self.orbit is None else np.array([*self.orbit.position_constants, self.orbit.mu])
        return (orbit, self.J_B.ravel().copy(), np.array(self._tau_N), np.array(self._tau_B), self.orbit is not None,
                self._walk, WALK_KNOT_S)

    def _walk_xyz(self, t: float) -> Vector:
        if self._walk == 0.0:
            return (0.0, 0.0, 0.0)
        s = t / WALK_KNOT_S if t > 0.0 else 0.0
        i = int(s)
        knots = self._knot_rows
        if i + 1 >= len(knots):
            self._draw_knots(i + 1)
            knots = self._knot_rows
        f = s - i
        g = 1.0 - f
        (a0, a1, a2), (b0, b1, b2) = knots[i], knots[i + 1]
        return (g * a0 + f * b0, g * a1 + f * b1, g * a2 + f * b2)

    def _parts_xyz(self, t: float, C: Rows) -> tuple[Vector, Vector]:
        """The gravity-gradient torque and the residual torque in B, each three Python floats."""
        (c00, c01, c02), (c10, c11, c12), (c20, c21, c22) = C
        if self.orbit is None:
            gravity_gradient = (0.0, 0.0, 0.0)
        else:
            p0, p1, p2 = self.orbit.position_xyz(t)
            r0, r1, r2 = r_B = (c00 * p0 + c10 * p1 + c20 * p2, c01 * p0 + c11 * p1 + c21 * p2,
                                c02 * p0 + c12 * p1 + c22 * p2)  # C^T r_N
            # J r term by term, left to right: the compiled stage callback's arithmetic (NumPy's BLAS
            # may fuse multiply-adds); a diagonal J gives J_ii r_i exactly, as any product would.
            (J00, J01, J02), (J10, J11, J12), (J20, J21, J22) = self._J_rows
            Jr_B = (J00 * r0 + J01 * r1 + J02 * r2, J10 * r0 + J11 * r1 + J12 * r2, J20 * r0 + J21 * r1 + J22 * r2)
            gravity_gradient = gravity_gradient_xyz(r_B, Jr_B, self.orbit.mu)
        n0, n1, n2 = self._tau_N
        b0, b1, b2 = self._tau_B
        w0, w1, w2 = self._walk_xyz(t)
        return gravity_gradient, ((c00 * n0 + c10 * n1 + c20 * n2) + b0 + w0,  # C^T tau_N + tau_B + w
                                  (c01 * n0 + c11 * n1 + c21 * n2) + b1 + w1,
                                  (c02 * n0 + c12 * n1 + c22 * n2) + b2 + w2)

    def torque_xyz(self, t: float, C: Rows) -> Vector:
        """:meth:`torque_B` for the attitude ``C`` given as rows of Python floats."""
        (g0, g1, g2), (r0, r1, r2) = self._parts_xyz(t, C)
        return (g0 + r0, g1 + r1, g2 + r2)

    def torque_at_quaternion(self, t: float, q_BN: np.ndarray) -> Vector:
        """:meth:`torque_B` at the attitude ``q_BN`` (4,) wxyz, normalised here (an integrator
        stage's quaternion is not unit), as three Python floats."""
        w, x, y, z = q_BN.tolist()
        s = math.sqrt(w * w + x * x + y * y + z * z)
        return self.torque_xyz(t, dcm_rows(w / s, x / s, y / s, z / s))

    def walk_B(self, t: float) -> np.ndarray:
        """The random-walk torque ``w(t)`` (3,) [N m] in B (zero without a walk)."""
        return np.array(self._walk_xyz(t))

    def parts_B(self, t: float, C_BN: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The gravity-gradient torque (3,) [N m] in B (zero without an orbit) and the residual
        torque (3,) [N m] in B (constants and walk) at ``t`` [s], attitude ``C_BN``, from one
        evaluation; their sum is :meth:`torque_B`."""
        gravity_gradient, residual = self._parts_xyz(t, C_BN.tolist())
        return np.array(gravity_gradient), np.array(residual)

    def torque_B(self, t: float, C_BN: np.ndarray) -> np.ndarray:
        """The whole external torque (3,) [N m] in B at ``t`` [s], attitude ``C_BN`` (``v_N = C_BN v_B``)."""
        return np.array(self.torque_xyz(t, C_BN.tolist()))


def make_environment(orbit: OrbitConfig | None, environment: EnvironmentConfig | None, J_B: np.ndarray,
                     seed: int = 0) -> Environment | None:
    """The :class:`Environment` of a scenario's ``[orbit]``/``[environment]``, None in the vacuum."""
    return None if environment is None else Environment(orbit, environment, J_B, seed)
