"""What the wheel-rate history can teach about ``theta``: the information matrix and its eigen-structure.

With ``Y_1(nu) = I_w (nu^T kron I_3)`` (eq. 4) and a constant ``R`` (eq. 8), the information
(inverse covariance, the Fisher information plus the prior's) of ``theta`` after the
samples ``nu_1 .. nu_k`` is

    ``Lambda_k = P(0)^-1 + I_w^2 G_k kron R^-1``,   ``G_k = sum_j nu_j nu_j^T``  (n x n),

EQUATIONS.md, "Structure worth knowing". With ``P(0) = I / c`` and the eigen-decompositions
``G_k = U diag(g) U^T``, ``R^-1 = V diag(r) V^T``,

    ``Lambda_k (u_i kron v_l) = (c + I_w^2 g_i r_l) (u_i kron v_l)``,

so the 3n eigenvectors are a wheel-space direction ``u_i`` times a bus axis ``v_l``. The
eigenvector ``u_i kron v_l`` measures the parameter combination
``v_l . sum_j u_ij a_j``: the momentum along bus axis ``v_l`` of the wheels turning in the
proportions ``u_i``. A direction of wheel space that the rates never visit (``g_i = 0``)
leaves its three combinations at the prior, whatever the noise level.

Errors in variables: the regressor uses measured rates ``nu + dnu`` with white noise of
standard deviation ``sigma_wheel`` per wheel, so ``E[G_measured] = G_true + k sigma^2 I_n``.
Every direction of the measured Gram carries at least the *noise floor* ``k sigma^2``,
fluctuating by the *noise spread* ``sigma^2 sqrt(2k)`` (the standard deviation of
``sum_j (u . dnu_j)^2``); a direction is excited only where its true eigenvalue clears that
spread. Least squares with the measured rates shrinks the combinations of a direction by
``g / (g + k sigma^2)`` (attenuation bias): a direction below the floor is pulled toward 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimators.regressor import as_covariance, require_positive

EXCITED_NOISE_SPREADS = 3.0  # a direction is excited when its Gram eigenvalue exceeds this many noise spreads
GRAM_RTOL = 1e-12  # Gram eigenvalues below this fraction of the largest are round-off


def as_rate_history(nus: np.ndarray, name: str = "nus") -> np.ndarray:
    """Return ``nus`` as a finite (k, n) float array of wheel rates [rad/s], k >= 0, n >= 1."""
    nus = np.asarray(nus, dtype=float)
    if nus.ndim != 2 or nus.shape[1] == 0 or not np.all(np.isfinite(nus)):
        raise ValueError(f"{name} must be a finite (k, n) array of wheel rates [rad/s], got shape {nus.shape}")
    return nus


def wheel_gram(nus: np.ndarray) -> np.ndarray:
    """Gram matrix ``G = sum_j nu_j nu_j^T`` (n, n) [rad^2/s^2] of a rate history ``nus`` (k, n)."""
    nus = as_rate_history(nus)
    return nus.T @ nus


def cumulative_gram(nus: np.ndarray) -> np.ndarray:
    """Running Gram matrices ``G_k = sum_{j <= k} nu_j nu_j^T`` of a rate history.

    Parameters
    ----------
    nus : (K, n) array
        Wheel rates of the samples absorbed [rad/s].

    Returns
    -------
    G : (K, n, n) array
        ``G_k`` for k = 1..K [rad^2/s^2].
    """
    nus = as_rate_history(nus)
    return np.cumsum(nus[:, :, None] * nus[:, None, :], axis=0)


def noise_floor(k: int, sigma_wheel: float) -> float:
    """``E[sum_j (u . dnu_j)^2] = k sigma^2`` [rad^2/s^2]: what noise alone adds to any unit direction of G."""
    return k * sigma_wheel**2


def noise_spread(k: int, sigma_wheel: float) -> float:
    """Standard deviation ``sigma^2 sqrt(2k)`` [rad^2/s^2] of the noise's contribution to a unit direction of G."""
    return sigma_wheel**2 * np.sqrt(2.0 * k)


def excitation_threshold(k: int, sigma_wheel: float, n_spreads: float = EXCITED_NOISE_SPREADS) -> float:
    """Smallest true Gram eigenvalue [rad^2/s^2] that rates with noise ``sigma_wheel`` reveal after k samples."""
    return n_spreads * noise_spread(k, sigma_wheel)


def excited_directions(g: np.ndarray, k: int, sigma_wheel: float,
                       n_spreads: float = EXCITED_NOISE_SPREADS) -> np.ndarray:
    """Which Gram eigenvalues ``g`` (n,) [rad^2/s^2] stand out of the noise after k samples.

    Excited: above :func:`excitation_threshold` and, so that noise-free rates do not count
    round-off as excitation, above ``GRAM_RTOL`` times the largest eigenvalue.
    """
    g = np.asarray(g, dtype=float)
    return g > max(excitation_threshold(k, sigma_wheel, n_spreads), GRAM_RTOL * max(float(g.max()), 0.0))


@dataclass(frozen=True)
class InformationEigen:
    """Eigen-decomposition of ``Lambda = c I + I_w^2 G kron R^-1``, eigenvalues ascending.

    Attributes
    ----------
    values : (3n,) array
        Eigenvalues ``c + I_w^2 g_i r_l`` [(unit of theta)^-2], ascending.
    wheel_index, bus_index : (3n,) int arrays
        ``i`` and ``l`` of each eigenvalue: its eigenvector is
        ``wheel_directions[:, i] kron bus_axes[:, l]``.
    gram_values : (n,) array
        Eigenvalues ``g`` of G [rad^2/s^2], ascending.
    wheel_directions : (n, n) array
        Unit eigenvectors ``u_i`` of G (columns), the wheel-space directions.
    noise_values : (3,) array
        Eigenvalues ``r`` of ``R^-1`` [(N m s)^-2], ascending.
    bus_axes : (3, 3) array
        Unit eigenvectors ``v_l`` of ``R^-1`` (columns), bus-frame axes.
    prior_precision : float
        ``c`` [(unit of theta)^-2].
    """

    values: np.ndarray
    wheel_index: np.ndarray
    bus_index: np.ndarray
    gram_values: np.ndarray
    wheel_directions: np.ndarray
    noise_values: np.ndarray
    bus_axes: np.ndarray
    prior_precision: float

    @property
    def vectors(self) -> np.ndarray:
        """Unit eigenvectors (3n, 3n), columns in the order of :attr:`values`."""
        U, V = self.wheel_directions, self.bus_axes
        return np.stack([np.kron(U[:, i], V[:, l]) for i, l in zip(self.wheel_index, self.bus_index)], axis=1)

    @property
    def data_to_prior(self) -> np.ndarray:
        """``I_w^2 g_i r_l / c`` (3n,): information from the data over the prior's, per eigen-direction."""
        return self.values / self.prior_precision - 1.0


def information_matrix(G: np.ndarray, R: np.ndarray, I_w: float, prior_precision: float) -> np.ndarray:
    """``Lambda = c I + I_w^2 G kron R^-1`` (3n, 3n), the information of theta, formed directly.

    Parameters
    ----------
    G : (n, n) array
        Wheel Gram matrix ``sum nu nu^T`` [rad^2/s^2].
    R : (3, 3) array
        Measurement noise covariance [(N m s)^2].
    I_w : float
        Wheel spin inertia [kg m^2].
    prior_precision : float
        ``c`` with ``P(0) = I / c``; 0 for the data alone.
    """
    G = _as_gram(G)
    R_inv = np.linalg.inv(as_covariance(R, 3, "R"))
    return prior_precision * np.eye(3 * G.shape[0]) + require_positive("I_w", I_w) ** 2 * np.kron(G, R_inv)


def information_eigen(G: np.ndarray, R: np.ndarray, I_w: float, prior_precision: float) -> InformationEigen:
    """Eigen-decomposition of :func:`information_matrix` through its Kronecker structure.

    One n x n and one 3 x 3 symmetric eigen-problem instead of a 3n x 3n one; the pairing of
    wheel directions and bus axes is what makes the result readable.

    Parameters
    ----------
    G : (n, n) array
        Wheel Gram matrix [rad^2/s^2] (symmetric positive semi-definite).
    R : (3, 3) array
        Measurement noise covariance [(N m s)^2].
    I_w : float
        Wheel spin inertia [kg m^2].
    prior_precision : float
        ``c`` with ``P(0) = I / c`` (the paper: 3), >= 0.

    Returns
    -------
    eigen : InformationEigen
        Eigenvalues ascending, each paired with its wheel direction and bus axis.
    """
    G = _as_gram(G)
    if not np.isfinite(prior_precision) or prior_precision < 0:
        raise ValueError(f"prior_precision must be a finite number >= 0, got {prior_precision!r}")
    g, U = np.linalg.eigh(G)
    r, V = np.linalg.eigh(np.linalg.inv(as_covariance(R, 3, "R")))
    values = prior_precision + require_positive("I_w", I_w) ** 2 * np.outer(g, r)  # (n, 3)
    order = np.argsort(values, axis=None, kind="stable")
    wheel_index, bus_index = np.unravel_index(order, values.shape)
    return InformationEigen(values.ravel()[order], wheel_index, bus_index, g, U, r, V, float(prior_precision))


def weakest_information(G_series: np.ndarray, R: np.ndarray, I_w: float, prior_precision: float) -> np.ndarray:
    """Per wheel direction, the smallest information eigenvalue ``c + I_w^2 g_i min(r)``, over time.

    Parameters
    ----------
    G_series : (K, n, n) array
        Gram matrices, e.g. from :func:`cumulative_gram`.
    R, I_w, prior_precision
        As in :func:`information_eigen`.

    Returns
    -------
    (K, n) array, ascending along the last axis: the weakest bus axis of each wheel-space
    direction; the first column is the smallest eigenvalue of ``Lambda_k``.
    """
    G_series = np.asarray(G_series, dtype=float)
    r_min = np.linalg.eigvalsh(np.linalg.inv(as_covariance(R, 3, "R")))[0]
    g = np.linalg.eigvalsh(0.5 * (G_series + np.swapaxes(G_series, 1, 2)))
    return prior_precision + require_positive("I_w", I_w) ** 2 * r_min * g


def _as_gram(G: np.ndarray) -> np.ndarray:
    G = np.asarray(G, dtype=float)
    if G.ndim != 2 or G.shape[0] != G.shape[1] or G.shape[0] == 0 or not np.all(np.isfinite(G)):
        raise ValueError(f"G must be a finite square (n, n) Gram matrix, got shape {G.shape}")
    return 0.5 * (G + G.T)
