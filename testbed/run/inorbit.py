"""What a run in orbit adds to the loop: the momentum of the measurement, and the in-orbit record.

In the vacuum the measurement (8) holds the known ``H_N(0)``. With ``[estimator] momentum =
"propagated"`` the momentum part (:class:`testbed.run.momentum.PropagatedMomentumModel`) holds
``H_N(t)`` moved by the modelled gravity gradient from the measured attitudes (the known
orbit, the filter's model J), and a residual-torque filter (:mod:`estimators.residual_torque_ekf`)
estimates what that leaves out. The planner that predicts the bus rate (the complement dither)
is told the filter's total momentum in B.

:class:`InOrbit` records, per sample, the environment's torque on the truth, the true and the
predicted total momentum, and the true and the estimated residual torque with its 1-sigma; and
the summary's in-orbit numbers. Nothing here exists in a vacuum run, whose bits stay as they were.
"""

from __future__ import annotations

import numpy as np

from estimators.consistency import nees
from testbed.config import Scenario
from testbed.geometry import quat_to_dcm
from testbed.run.results import IN_ORBIT


class InOrbit:
    """The in-orbit record of one run of ``scn`` with ``parts``, from the initial momentum ``H_N0`` [N m s]."""

    def __init__(self, scn: Scenario, parts, H_N0: np.ndarray, samples: int):
        self.environment = getattr(parts.plant, "environment", None)
        self.momentum = parts.momentum
        self.H_N_known = np.array(H_N0, dtype=float)
        self.residual_frame = scn.estimator.residual_frame  # the frame the filter estimates it in
        self.S = {f.name: np.full((samples, f.metadata["columns"]), np.nan) for f in IN_ORBIT}
        # What the parts have, decided once (their properties copy arrays at every call); the
        # momentum model's is asked of its class, since it has no momentum before it starts.
        self.estimator, self.planner = parts.estimator, parts.planner
        self._moves = hasattr(type(self.momentum), "H_N_")
        self._offset = hasattr(self.estimator, "momentum_offset_N_")
        self._residual = hasattr(self.estimator, "residual_torque_")
        self._tells_planner = hasattr(self.planner, "momentum_B")

    def predicted_momentum_N(self) -> np.ndarray:
        """The filter's total momentum: the modelled one plus its estimated offset, where it has one."""
        H = self.momentum.H_N_ if self._moves else self.H_N_known  # the model's, where it moves
        return H + self.estimator.momentum_offset_N_ if self._offset else H

    def record(self, k: int, state, q_BN_meas: np.ndarray | None) -> None:
        """Sample ``k``: the truth's torque and momentum, the filter's momentum and residual torque; the
        planner that predicts bus rates is told the estimated momentum in B, through the last
        measured attitude ``q_BN_meas`` (None before any sample arrived)."""
        S, C = self.S, quat_to_dcm(state.q_BN)
        H_pred = self.predicted_momentum_N()
        S["H_N_true"][k], S["H_N_predicted"][k] = state.H_N, H_pred
        if self.environment is not None:
            gravity_gradient_B, d_B = self.environment.parts_B(state.t, C)
            S["environment_torque_B"][k] = gravity_gradient_B + d_B  # torque_B's sum
            S["residual_torque_true"][k] = C @ d_B if self.residual_frame == "N" else d_B
        if self._residual:
            S["residual_torque_hat"][k] = self.estimator.residual_torque_
            S["residual_torque_sigma"][k] = np.sqrt(self.estimator.P_residual_torque_.diagonal())
        if self._tells_planner and q_BN_meas is not None:
            self.planner.momentum_B = quat_to_dcm(q_BN_meas).T @ H_pred

    def series(self, samples: int) -> dict:
        return {name: v[:samples] for name, v in self.S.items()}

    def summary(self, samples: int, theta_true: np.ndarray) -> dict:
        """The in-orbit fields of the run summary (docs/calibration.md, "In orbit")."""
        S = self.series(samples)
        out = {"max_environment_torque": float(np.nanmax(np.linalg.norm(S["environment_torque_B"], axis=1),
                                                         initial=0.0)),
               "momentum_prediction_error_norm": float(np.linalg.norm(S["H_N_predicted"][-1] - S["H_N_true"][-1]))}
        if self._residual:
            d_true = S["residual_torque_true"][-1]
            d_true = np.zeros(3) if np.any(np.isnan(d_true)) else d_true
            out["residual_torque_hat"] = [float(x) for x in self.estimator.residual_torque_]
            out["residual_torque_error_norm"] = float(np.linalg.norm(self.estimator.residual_torque_ - d_true))
            out["parameters_nees"] = nees(self.estimator.parameters_, np.concatenate([theta_true, d_true]),
                                          self.estimator.P_parameters_)
            out["parameters_nees_dof"] = int(self.estimator.parameters_.size)
        return out
