"""Wheel command profiles: the paper's nominal D(t) and a fixed test excitation."""

from __future__ import annotations

import numpy as np


def paper_nominal(t: float) -> np.ndarray:
    """The paper's nominal wheel acceleration D(t) (4,) [rad/s^2], Section 4."""
    return np.array([0.0, np.sin(0.05 * t + np.pi / 2), np.sin(0.01 * t + np.pi / 4), 0.0])


def test_excitation(t: float) -> np.ndarray:
    """A fixed smooth excitation n(t) (4,) [rad/s^2] of order 0.5, for the cross-check.

    Incommensurate frequencies so the wheel rates visit all of wheel space.
    """
    return 0.5 * np.array([np.sin(0.02 * t), np.cos(0.013 * t), np.sin(0.007 * t + 1.0), np.cos(0.03 * t)])
