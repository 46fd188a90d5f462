"""Wheel-rate estimation from the commanded wheel accelerations and the tachometers.

The regressor ``Y_1(nu)`` (eq. 4) needs the wheel rates relative to the bus. The tachometer
rates ``nu_meas = nu + v``, ``v ~ N(0, sigma_wheel^2)`` per wheel and sample, put their noise
into the regressor (errors in variables: the least-squares estimate of ``theta`` shrinks toward
0 and its covariance is overconfident). The flight computer also knows the commanded relative
wheel accelerations ``u = nu_dot_cmd`` (it sent them), which the drive delivers almost
exactly: the integral of the commands carries the rate changes without tachometer noise, and
the tachometers only have to pin down where that integral starts.

Model (one Kalman filter, state ``nu`` (n,) [rad/s]; all matrices diagonal):

* prediction over a command held for ``dt`` [s]: ``nu+ = nu + u dt + w``,
  ``w ~ N(0, Q)``, ``Q = (sigma_drive dt)^2 I_n``;
* correction by the tachometers: ``nu_meas = nu + v``, ``R = diag(sigma_wheel^2)``.

``w`` is what the drive does not deliver: the achieved mean acceleration over a command is
``u + e`` with ``e`` the drive error (tracking error, friction, clipping at a torque or speed
limit), so ``w = e dt``. Taking the errors of successive commands as independent, zero-mean
with standard deviation ``sigma_drive`` [rad/s^2] makes the rate a random walk; that is
``Q`` above.

Choosing ``sigma_drive``:

* from the drive's achieved-versus-commanded mean-acceleration error per command (the
  ``drive_error`` [rad/s^2] of the simulator, a maximum over the wheels, so an upper bound per
  wheel): for errors that change sign from command to command, their RMS;
* for a persistent error of size ``b`` [rad/s^2] (friction, a saturated drive), the random
  walk does not describe it: in steady state (gain ``K ~ sigma_drive dt / sigma_wheel`` for
  ``sigma_drive dt << sigma_wheel``) the estimate lags by ``(1 - K) b dt / K ~ b sigma_wheel /
  sigma_drive`` while the filter claims ``P ~ sigma_drive dt sigma_wheel``. Per wheel the
  normalized error squared is then ``~ b^2 sigma_wheel / (sigma_drive^3 dt)`` from the lag
  plus ``~ 1/2`` from the tachometer noise (the filter expects 1), so take
  ``sigma_drive >= (2 b^2 sigma_wheel / dt)^(1/3)``: e.g. ``b = 1e-3``, ``sigma_wheel = 2``,
  ``dt = 1``: ``sigma_drive >= 0.016``. ``sigma_drive = b`` would lag by ``sigma_wheel``,
  tens of claimed standard deviations;
* the larger of the two applies. Without friction or limits the simulated drive is exact to
  ~1e-12 rad/s^2, and ``sigma_drive = 0`` is then appropriate.

``sigma_drive = 0`` trusts the commands completely: the filter is then exactly the integral of
the commands plus the mean offset of the tachometers from it,
``nu_hat_k = S_k + mean_{j <= k}(nu_meas_j - S_j)``, ``S_k = sum_{j < k} u_j dt_j``, with
``P_k = sigma_wheel^2 / k`` (from the first sample; with a prior ``(nu0, P0)`` the mean is
information-weighted with it). Its covariance then keeps shrinking, so any persistent drive
error eventually exceeds it.

Use with RLS: pass ``nu_hat_`` as the regressor's rates and
:func:`estimators.measurement.rate_aware_covariance` with ``P_nu_`` as the sample's ``R`` to
:meth:`estimators.rls.RecursiveLeastSquares.update`. The rate errors of successive samples are
correlated (the error of the tachometer average that fixes the level of the rates is shared by
every later sample), which a per-sample ``R`` cannot express: RLS's covariance is then somewhat
optimistic, mostly along the constant part of the rates: in the synthetic identification of
the tests, the expected NEES of the 12 axis parameters is 12.7 instead of 12.
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import KalmanFilter

from estimators.regressor import as_covariance, require_positive


def per_wheel_values(name: str, value: float | np.ndarray, n: int, positive: bool) -> np.ndarray:
    """``value`` (scalar or (n,)) as an (n,) float array; ValueError unless finite and > 0 (or >= 0)."""
    array = np.asarray(value, dtype=float)
    rule = "> 0" if positive else ">= 0"
    if (array.shape not in ((), (n,)) or not np.all(np.isfinite(array))
            or np.any(array <= 0 if positive else array < 0)):
        raise ValueError(f"{name} must be a finite number or ({n},) array {rule}, got {value!r}")
    return np.broadcast_to(array, (n,)).copy()


def finite_vector(name: str, value: np.ndarray, n: int, unit: str) -> np.ndarray:
    """``value`` as a finite (n,) float array, or ValueError naming ``name``."""
    array = np.asarray(value, dtype=float)
    if array.shape != (n,) or not np.isfinite(array).all():
        raise ValueError(f"{name} must be a finite ({n},) array [{unit}], got {value!r}")
    return array


class WheelRateFilter:
    """Kalman filter of the wheel rates from the commanded accelerations and the tachometers.

    Model and the choice of ``sigma_drive``: module docstring. Call :meth:`predict` once per
    command (the acceleration held over ``dt``) and :meth:`update` once per tachometer sample;
    leave out :meth:`update` where a sample is missing.

    Parameters
    ----------
    n_wheels : int
        Number of wheels n >= 1.
    sigma_wheel : float or (n,) array
        Tachometer noise standard deviation per wheel [rad/s], > 0.
    sigma_drive : float or (n,) array
        Standard deviation of the drive's mean-acceleration error per command [rad/s^2], >= 0.
    nu0 : (n,) array, optional
        Prior mean of the wheel rates relative to the bus [rad/s]. None: no prior, the first
        tachometer sample initializes the state (``nu = nu_meas``, ``P = R``, the update from
        a flat prior); predictions before it change nothing.
    P0 : (n, n) array, optional
        Prior covariance [(rad/s)^2]; given together with ``nu0``.

    Attributes
    ----------
    nu_hat_ : (n,) array or None
        Current rate estimate [rad/s] (a copy); None before the first sample without a prior.
    P_nu_ : (n, n) array or None
        Its error covariance [(rad/s)^2] (a copy); None like ``nu_hat_``.
    n_updates_ : int
        Number of tachometer samples absorbed.
    """

    def __init__(self, n_wheels: int, sigma_wheel: float | np.ndarray, sigma_drive: float | np.ndarray,
                 nu0: np.ndarray | None = None, P0: np.ndarray | None = None):
        if isinstance(n_wheels, bool) or not isinstance(n_wheels, (int, np.integer)) or n_wheels < 1:
            raise ValueError(f"n_wheels must be an integer >= 1, got {n_wheels!r}")
        self.n_wheels = int(n_wheels)
        self.sigma_wheel = per_wheel_values("sigma_wheel", sigma_wheel, self.n_wheels, positive=True)
        self.sigma_drive = per_wheel_values("sigma_drive", sigma_drive, self.n_wheels, positive=False)
        if (nu0 is None) != (P0 is None):
            raise ValueError(f"nu0 and P0 must be given together or not at all, got nu0={nu0!r}, P0={P0!r}")
        self._kf = KalmanFilter(dim_x=self.n_wheels, dim_z=self.n_wheels)
        self._kf.F = np.eye(self.n_wheels)
        self._kf.H = np.eye(self.n_wheels)
        self._kf.R = np.diag(self.sigma_wheel**2)
        self._initialized = nu0 is not None
        if self._initialized:
            self._kf.x = finite_vector("nu0", nu0, self.n_wheels, "rad/s").reshape(-1, 1).copy()
            self._kf.P = as_covariance(P0, self.n_wheels, "P0").copy()
        self.n_updates_ = 0

    @property
    def nu_hat_(self) -> np.ndarray | None:
        return self._kf.x[:, 0].copy() if self._initialized else None

    @property
    def P_nu_(self) -> np.ndarray | None:
        return self._kf.P.copy() if self._initialized else None

    def predict(self, u: np.ndarray, dt: float) -> None:
        """Propagate over one command: ``nu+ = nu + u dt``, ``P+ = P + (sigma_drive dt)^2 I``.

        Parameters
        ----------
        u : (n,) array
            Commanded wheel acceleration relative to the bus, held over ``dt`` [rad/s^2].
        dt : float
            Duration of the command [s], > 0.
        """
        u = finite_vector("u", u, self.n_wheels, "rad/s^2")
        dt = require_positive("dt", dt)
        if not self._initialized:
            return  # a flat prior stays flat
        self._kf.predict(u=u.reshape(-1, 1), B=dt * np.eye(self.n_wheels), Q=np.diag((self.sigma_drive * dt) ** 2))

    def update(self, nu_meas: np.ndarray) -> None:
        """Correct with one tachometer sample ``nu_meas = nu + v`` (n,) [rad/s]."""
        nu_meas = finite_vector("nu_meas", nu_meas, self.n_wheels, "rad/s")
        if self._initialized:
            self._kf.update(nu_meas.reshape(-1, 1))
        else:
            self._kf.x = nu_meas.reshape(-1, 1).copy()
            self._kf.P = self._kf.R.copy()
            self._initialized = True
        self.n_updates_ += 1
