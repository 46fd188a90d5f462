"""Wheel command profiles: the paper's nominal D(t) and a fixed test excitation."""

from __future__ import annotations

import numpy as np


def paper_nominal(t: float, n_wheels: int = 4) -> np.ndarray:
    """The paper's nominal wheel acceleration D(t) (n,) [rad/s^2], Section 4.

    The paper has four wheels; wheels beyond the fourth get 0 (a stand-in until a nominal
    command for n wheels exists).
    """
    D = np.zeros(n_wheels)
    D[:4] = [0.0, np.sin(0.05 * t + np.pi / 2), np.sin(0.01 * t + np.pi / 4), 0.0]
    return D


def test_excitation(t: float, n_wheels: int = 4) -> np.ndarray:
    """A fixed smooth excitation n(t) (n,) [rad/s^2] of order 0.5, for the cross-check.

    Incommensurate frequencies so the wheel rates visit all of wheel space; wheels beyond
    the fourth get sines of 0.017, 0.023, ... rad/s.
    """
    first = [np.sin(0.02 * t), np.cos(0.013 * t), np.sin(0.007 * t + 1.0), np.cos(0.03 * t)]
    more = [np.sin((0.017 + 0.006 * k) * t + 0.5 * k) for k in range(n_wheels - 4)]
    return 0.5 * np.array(first + more)
