"""The local-gradient null motion excitation of Leve & Jah (eqs. 13-14, the paper's Case 2)."""

from __future__ import annotations

from collections import deque

import numpy as np

from estimators.regressor import as_wheel_rates, require_positive, spin_inertia_scale


def excitation_objective(nu_window: np.ndarray, I_w: float) -> tuple[float, np.ndarray]:
    """Leve & Jah's ``f = sum_ij q_i^T q_j`` (eq. 13) and its gradient w.r.t. the newest rates.

    ``q_i`` are the columns of ``Q = sum_s Y_1(nu_s)^T Y_1(nu_s)`` over the window (eq. 14), so
    ``f = |Q 1|^2``. With ``Y_1^T Y_1 = I_w^2 (nu nu^T) kron I_3`` and
    ``(nu nu^T kron I_3) 1 = (1^T nu) (nu kron 1_3)``: ``Q 1 = I_w^2 v kron 1_3`` with
    ``v = sum_s (1^T nu_s) nu_s``, hence ``f = 3 I_w^4 |v|^2`` and, for the newest sample
    ``nu``, ``df/dnu = 6 I_w^4 [(1^T nu) v + (v^T nu) 1]``.

    Parameters
    ----------
    nu_window : (Nb, n) array
        Wheel rates [rad/s] of the window, oldest first; the last row is ``nu(t)``.
    I_w : float
        Wheel spin inertia [kg m^2].

    Returns
    -------
    f : float [(N m s)^4]
    grad : (n,) array
        ``df / dnu(t)``.
    """
    v = nu_window.T @ nu_window.sum(axis=1)
    nu = nu_window[-1]
    I_w4 = I_w**4
    return 3.0 * I_w4 * float(v @ v), 6.0 * I_w4 * (nu.sum() * v + (v @ nu) * np.ones(nu.size))


class LocalGradient:
    """Local-gradient NME of Leve & Jah (eqs. 13-14, the paper's Case 2).

    ``n = -gain * grad / |grad|``, ``grad = df/dnu(t)`` from :func:`excitation_objective` over
    the last ``window`` calls (current one included). The paper gives neither gain, window
    nor normalisation; these choices are ours:

    * sign: with ``nu_dot = D - Gamma n`` the excitation adds ``gain Gamma grad / |grad|`` to
      ``nu_dot``, whose rate of change of ``f`` is ``grad^T Gamma grad / |grad| >= 0``: it
      climbs ``f`` within the null space;
    * ``n`` lies along the full gradient as the paper states; ``Gamma`` removes the part the
      bus would feel. Unit normalisation makes ``|n| = gain``; ``gain = 1`` gives the order-1
      excitation of the paper's Fig. 10;
    * ``window = 10`` samples; ``n = 0`` where the gradient vanishes (all rates zero).

    Parameters
    ----------
    I_w : float or (n,) array
        Wheel spin inertia [kg m^2], common or per wheel; per-wheel inertias ``I_ref s`` enter
        :func:`excitation_objective` as the scaled rates ``s nu`` with ``I_ref``.
    gain : float
        ``|n|`` [rad/s^2], > 0.
    window : int
        ``Nb``, the number of samples in ``Q`` (eq. 14), >= 1.
    """

    in_null_space = True

    def __init__(self, I_w: float | np.ndarray, gain: float = 1.0, window: int = 10):
        self.I_w, self.inertia_scale = spin_inertia_scale(I_w)
        self.gain = require_positive("gain", gain)
        if not isinstance(window, (int, np.integer)) or window < 1:
            raise ValueError(f"window must be an integer >= 1 (samples), got {window!r}")
        self.window = int(window)
        self._history: deque[np.ndarray] = deque(maxlen=self.window)

    def plan(self, t: float, theta_hat: np.ndarray, P: np.ndarray | None, nu: np.ndarray, D: np.ndarray) -> np.ndarray:
        """Excitation for this sample; only ``nu`` is used (``f`` does not depend on the rest)."""
        nu = as_wheel_rates(nu)
        if self._history and self._history[-1].size != nu.size:
            raise ValueError(f"nu has {nu.size} wheel rates; earlier calls had {self._history[-1].size} (call reset())")
        self._history.append(nu.copy())
        _, grad = excitation_objective(np.array(self._history) * self.inertia_scale, self.I_w)
        grad = grad * self.inertia_scale  # d f / d nu of the scaled rates
        norm = np.linalg.norm(grad)
        return np.zeros(nu.size) if norm == 0.0 else -self.gain / norm * grad

    def reset(self) -> None:
        self._history.clear()

    def excitation_weight(self, t: float) -> None:
        return None
