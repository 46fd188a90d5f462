"""Wheel command profiles: the paper's nominal D(t) (a function, and the part of a run) and a fixed test excitation."""

from __future__ import annotations

import numpy as np

PAPER_WHEELS = 4  # the paper's wheel count (Section 4)


def paper_nominal(t: float, n_wheels: int = PAPER_WHEELS) -> np.ndarray:
    """The paper's nominal wheel acceleration D(t) (n_wheels,) [rad/s^2], Section 4.

    The paper gives D for its four wheels: ``sin(0.05 t + pi/2)`` on wheel 2,
    ``sin(0.01 t + pi/4)`` on wheel 3, zero on wheels 1 and 4. For ``n_wheels > 4`` the
    added wheels get zero: D stands for the attitude controller's command, which the paper
    chooses only to keep wheels turning, and leaving it on wheels 2 and 3 keeps the first
    four wheels' commands exactly the paper's, so a larger array differs from the paper's
    case only by its added wheels (which the null-motion excitation drives like the others).

    Parameters
    ----------
    t : float
        Time [s].
    n_wheels : int
        Wheel count n >= 4.

    Returns
    -------
    (n_wheels,) array [rad/s^2]
    """
    if isinstance(n_wheels, bool) or not isinstance(n_wheels, (int, np.integer)) or n_wheels < PAPER_WHEELS:
        raise ValueError(f"the nominal D(t) is defined for n >= {PAPER_WHEELS} wheels, got {n_wheels!r}")
    D = np.zeros(int(n_wheels))
    D[1], D[2] = np.sin(0.05 * t + np.pi / 2), np.sin(0.01 * t + np.pi / 4)
    return D


class PaperNominal:
    """The paper's nominal D(t) (:func:`paper_nominal`) for ``n_wheels`` wheels, as a part of a run.

    Called with ``t`` [s], returns D(t) (n_wheels,) [rad/s^2]: what the loop commands beside the
    excitation, and what a planner may look ahead at. ``name`` labels it.
    """

    name = "paper"

    def __init__(self, n_wheels: int):
        paper_nominal(0.0, n_wheels)  # refuses a wheel count it is not defined for
        self.n_wheels = n_wheels

    def __call__(self, t: float) -> np.ndarray:
        return paper_nominal(t, self.n_wheels)


def test_excitation(t: float, n_wheels: int = 4) -> np.ndarray:
    """A fixed smooth excitation n(t) (n,) [rad/s^2] of order 0.5, for the cross-check.

    Incommensurate frequencies so the wheel rates visit all of wheel space; wheels beyond
    the fourth get sines of 0.017, 0.023, ... rad/s.
    """
    first = [np.sin(0.02 * t), np.cos(0.013 * t), np.sin(0.007 * t + 1.0), np.cos(0.03 * t)]
    more = [np.sin((0.017 + 0.006 * k) * t + 0.5 * k) for k in range(n_wheels - 4)]
    return 0.5 * np.array(first + more)
