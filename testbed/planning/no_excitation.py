"""The planner without excitation: the nominal command alone."""

from __future__ import annotations

import numpy as np

from estimators.regressor import as_wheel_rates


class NoExcitation:
    """``n = 0``: the nominal command alone (the paper's Case 1 and Fig. 18)."""

    in_null_space = True

    def plan(self, t: float, theta_hat: np.ndarray, P: np.ndarray | None, nu: np.ndarray, D: np.ndarray) -> np.ndarray:
        return np.zeros(as_wheel_rates(nu).size)

    def reset(self) -> None:
        pass

    def excitation_weight(self, t: float) -> None:
        return None
