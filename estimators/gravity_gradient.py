"""The gravity-gradient torque of a circular orbit, and the total momentum it moves.

Conventions are Basilisk's (``Basilisk.architecture.astroConstants``), so that its
``GravityGradientEffector`` and these functions can be compared without translation:
``MU_EARTH`` [m^3/s^2], ``R_EARTH`` [m], N the Earth-centred inertial frame.

Circular orbit of radius ``r``, inclination ``i``, right ascension of the ascending node
``Omega`` and argument of latitude ``u = u0 + n t``, ``n = sqrt(mu / r^3)``::

    r_N(t) = R3(-Omega) R1(-i) [cos u, sin u, 0]^T r

Gravity-gradient torque about the centre of mass of a rigid body of inertia ``J_B`` (the
locked inertia: the wheels' mass is part of the body; their spin adds no torque) at
``r_B = C_BN^T r_N``: expanding the point-mass potential to second order in the body's size,

    tau_B = 3 mu / r^5  r_B x (J_B r_B)

(Hughes, *Spacecraft Attitude Dynamics*, sec. 8.2; Basilisk's effector uses the same form).

:class:`PropagatedMomentum` carries the total momentum ``H_N(t)`` forward with the modelled
torque, from the *measured* attitudes of two successive samples (trapezoid rule:
``H_N += dt (tau_N(t0, C0) + tau_N(t1, C1)) / 2``), the known orbit and the filter's model
``J_B``; what the model does not hold (a residual torque, the model's error) is left to the
estimator (:mod:`estimators.residual_torque_ekf`).

This module never imports ``testbed``; the truth uses it too (the formula is not the thing
under test there: Basilisk's effector is its independent check).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

MU_EARTH = 3.98600436e14  # [m^3/s^2], Basilisk's astroConstants.MU_EARTH * 1e9
R_EARTH = 6378136.6  # [m], Basilisk's astroConstants.REQ_EARTH * 1e3


@dataclass(frozen=True)
class CircularOrbit:
    """A circular orbit about a point-mass Earth.

    Attributes
    ----------
    radius_m : float [m], from the Earth's centre (``R_EARTH + altitude``)
    inclination_rad, raan_rad, arg_latitude0_rad : float [rad], ``u(0) = arg_latitude0_rad``
    mu : float [m^3/s^2]
    """

    radius_m: float
    inclination_rad: float
    raan_rad: float
    arg_latitude0_rad: float
    mu: float = MU_EARTH

    def __post_init__(self) -> None:
        if not (np.isfinite(self.radius_m) and self.radius_m > R_EARTH):
            raise ValueError(f"orbit radius {self.radius_m!r} m must be finite and above the Earth's radius {R_EARTH} m")
        for name in ("inclination_rad", "raan_rad", "arg_latitude0_rad", "mu"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)!r}")

    @property
    def mean_motion(self) -> float:
        """``n = sqrt(mu / r^3)`` [rad/s]."""
        return float(np.sqrt(self.mu / self.radius_m**3))

    @cached_property
    def position_constants(self) -> tuple[float, ...]:
        """``(r, u0, n, cos i, sin i, cos Omega, sin Omega)`` as Python floats, computed once."""
        return (float(self.radius_m), float(self.arg_latitude0_rad), self.mean_motion,
                *(float(f(a)) for a in (self.inclination_rad, self.raan_rad) for f in (np.cos, np.sin)))

    def position_xyz(self, t: float) -> tuple[float, float, float]:
        """``r_N(t)`` [m] (module docstring) as three Python floats: the arithmetic of
        :meth:`position_N`, for the truth's torque at every integrator stage."""
        r, u0, n, ci, si, cO, sO = self.position_constants
        u = u0 + n * t
        cu, su = math.cos(u), math.sin(u)
        return (r * (cO * cu - sO * ci * su), r * (sO * cu + cO * ci * su), r * (si * su))

    def position_N(self, t: float) -> np.ndarray:
        """``r_N(t)`` (3,) [m] (module docstring)."""
        return np.array(self.position_xyz(t))

    def velocity_N(self, t: float) -> np.ndarray:
        """``v_N(t) = d r_N / dt`` (3,) [m/s]."""
        u = self.arg_latitude0_rad + self.mean_motion * t
        cu, su = np.cos(u), np.sin(u)
        ci, si = np.cos(self.inclination_rad), np.sin(self.inclination_rad)
        cO, sO = np.cos(self.raan_rad), np.sin(self.raan_rad)
        return self.radius_m * self.mean_motion * np.array([-cO * su - sO * ci * cu, -sO * su + cO * ci * cu, si * cu])


def gravity_gradient_torque_B(r_B: np.ndarray, J_B: np.ndarray, mu: float = MU_EARTH) -> np.ndarray:
    """``tau_B = 3 mu / r^5 r_B x (J_B r_B)`` (3,) [N m].

    Parameters
    ----------
    r_B : (3,) [m] position of the centre of mass from the Earth's centre, in B
    J_B : (3, 3) [kg m^2] locked inertia about the centre of mass, in B
    mu : float [m^3/s^2]

    Returns
    -------
    tau_B : (3,) [N m] the torque about the centre of mass, in B
    """
    r = np.asarray(r_B, dtype=float)
    return np.array(gravity_gradient_xyz(tuple(r.tolist()), tuple((J_B @ r).tolist()), mu))


def gravity_gradient_xyz(r_B: tuple[float, float, float], Jr_B: tuple[float, float, float], mu: float = MU_EARTH
                         ) -> tuple[float, float, float]:
    """:func:`gravity_gradient_torque_B` on Python floats (``r_B`` [m] and ``Jr_B = J_B r_B``
    [kg m^3]), returning three: the same arithmetic, for a caller at every integrator stage."""
    r0, r1, r2 = r_B
    Jr0, Jr1, Jr2 = Jr_B
    rr = r0 * r0 + r1 * r1 + r2 * r2
    k = 3.0 * mu / (rr * rr * math.sqrt(rr))
    return (k * (r1 * Jr2 - r2 * Jr1), k * (r2 * Jr0 - r0 * Jr2), k * (r0 * Jr1 - r1 * Jr0))


def gravity_gradient_torque_N(orbit: CircularOrbit, J_B: np.ndarray, t: float, C_BN: np.ndarray) -> np.ndarray:
    """The gravity-gradient torque (3,) [N m] in N at ``t`` [s] for the attitude ``C_BN``
    (``v_N = C_BN v_B``)."""
    return C_BN @ gravity_gradient_torque_B(C_BN.T @ orbit.position_N(t), J_B, orbit.mu)


class PropagatedMomentum:
    """The total momentum ``H_N(t)`` [N m s] moved by the modelled gravity gradient.

    Parameters
    ----------
    H_N0 : (3,) [N m s] the total momentum at the first sample (the paper's known H_N)
    orbit : CircularOrbit or None (None: no modelled torque, ``H_N`` stays ``H_N0``)
    J_B : (3, 3) [kg m^2] the filter's model of the locked inertia

    Attributes
    ----------
    H_N_ : (3,) [N m s] the modelled total momentum at the last sample
    t_ : float [s] the time of the last sample
    """

    def __init__(self, H_N0: np.ndarray, orbit: CircularOrbit | None, J_B: np.ndarray):
        self.H_N_ = np.array(H_N0, dtype=float)
        if self.H_N_.shape != (3,) or not np.all(np.isfinite(self.H_N_)):
            raise ValueError(f"H_N0 must be a finite (3,) momentum [N m s], got {H_N0!r}")
        self.orbit, self.J_B = orbit, np.asarray(J_B, dtype=float)
        self.t_, self._tau_N = None, None

    def _torque_N(self, t: float, C_BN: np.ndarray) -> np.ndarray:
        return np.zeros(3) if self.orbit is None else gravity_gradient_torque_N(self.orbit, self.J_B, t, C_BN)

    def advance(self, t: float, C_BN: np.ndarray) -> np.ndarray:
        """Move ``H_N_`` to the sample at ``t`` [s] with measured attitude ``C_BN`` (3, 3) and return it
        (the first call only sets the start)."""
        tau_N = self._torque_N(t, np.asarray(C_BN, dtype=float))
        if self.t_ is not None:
            self.H_N_ = self.H_N_ + 0.5 * (t - self.t_) * (self._tau_N + tau_N)
        self.t_, self._tau_N = float(t), tau_N
        return self.H_N_.copy()

    def along(self, t: np.ndarray, C_BN: np.ndarray, lost: np.ndarray | None = None) -> np.ndarray:
        """:meth:`advance` over the next ``k`` rows of a log, in order: the modelled ``H_N`` (k, 3)
        [N m s] at each row that arrived (NaN at a lost one, which does not move it: the next row's
        step spans the gap, as a run's momentum model steps over a lost sample).

        Parameters
        ----------
        t : (k,) [s] the rows' times, increasing (after those of earlier calls)
        C_BN : (k, 3, 3) the measured attitudes (``v_N = C_BN v_B``; not read in lost rows)
        lost : (k,) bool, optional, the rows whose sample was lost
        """
        t, C_BN = np.asarray(t, dtype=float), np.asarray(C_BN, dtype=float)
        lost = np.zeros(len(t), dtype=bool) if lost is None else np.asarray(lost, dtype=bool)
        if C_BN.shape != (len(t), 3, 3) or lost.shape != t.shape:
            raise ValueError(f"C_BN must be (k, 3, 3) and lost (k,) for k = {len(t)} times, got {C_BN.shape} and "
                             f"{lost.shape}")
        H_N = np.full((len(t), 3), np.nan)
        for j in np.flatnonzero(~lost):
            H_N[j] = self.advance(float(t[j]), C_BN[j])
        return H_N
