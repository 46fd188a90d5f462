"""Limits on the excitation: its size, and the wheel speeds it may drive to (beyond the paper)."""

from __future__ import annotations

import numpy as np


def limit_excitation(n: np.ndarray, Gamma: np.ndarray, nu: np.ndarray, D: np.ndarray, dT: float,
                     max_speed: float) -> tuple[np.ndarray, bool]:
    """Scale ``n`` down so the excitation drives no wheel past ``max_speed`` by the next sample.

    The one-step prediction (6), ``nu + dT (D - alpha Gamma n)``, must stay within
    ``+-max_speed`` [rad/s] for every wheel the nominal command alone keeps within it (a wheel
    that D drives past the limit is the drive's to clip, not the excitation's). Returns
    ``alpha n`` with the largest ``alpha`` in [0, 1] that does so, and whether ``alpha < 1``.
    """
    base = nu + dT * D
    step = -dT * (Gamma @ n)
    alpha = 1.0
    for b, d in zip(base, step):
        if abs(b) > max_speed or d == 0.0:
            continue
        bound = max_speed if d > 0 else -max_speed
        alpha = min(alpha, (bound - b) / d)
    alpha = max(alpha, 0.0)
    return alpha * n, alpha < 1.0


def saturate(n: np.ndarray, max_norm: float) -> np.ndarray:
    """``n`` scaled down to ``|n| <= max_norm`` (its direction kept), as it is within it."""
    if max_norm == float("inf"):  # no limit: not even the norm's cost
        return n
    size = float(np.linalg.norm(n))
    return n * (max_norm / size) if size > max_norm else n
