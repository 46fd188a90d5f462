"""A run with an estimator and a planner of the user's own, neither of the registry: the run uses
them, labels its summary with their names, and takes nothing of the scenario's in their place."""

import numpy as np

from estimators.regressor import regressor
from testbed.config import get_scenario
from testbed.run import run
from testbed.run.parts import flight_model


class InformationFormLeastSquares:
    """Least squares in information form: Lambda = P0^-1 + sum Y^T R^-1 Y, theta = Lambda^-1 b.

    The same estimate RLS (eqs. 9-10) computes recursively, by another road: the reference
    against which the registry's RLS is compared below.
    """

    name = "info-form-ls"
    estimates_momentum = False
    nu_hat_ = None

    def __init__(self, theta0, p0, R, I_w):
        self.info = np.eye(theta0.size) / p0
        self.b = self.info @ theta0
        self.R_inv, self.I_w, self.updates = np.linalg.inv(R), I_w, 0

    @property
    def theta_(self):
        return np.linalg.solve(self.info, self.b)

    @property
    def P_(self):
        return np.linalg.inv(self.info)

    def update(self, nu, y, dt=None, context=None):
        Y = regressor(nu, self.I_w)
        self.info = self.info + Y.T @ self.R_inv @ Y
        self.b = self.b + Y.T @ self.R_inv @ y
        self.updates += 1

    def repair_covariance(self):
        return False


class SlowSines:
    """An open-loop excitation of fixed sines (the same whatever the estimate), with a weight."""

    name = "slow-sines"
    in_null_space = True

    def __init__(self):
        self.calls = 0

    def plan(self, t, theta_hat, P, nu, D):
        self.calls += 1
        return 0.2 * np.sin(0.01 * t + np.arange(4.0))

    def reset(self):
        pass

    def excitation_weight(self, t):
        return 0.5


def test_custom_estimator_and_planner_run_in_place_and_label_the_summary():
    scn = get_scenario("paper-case3").replace(duration=200.0)  # the scenario names rls and receding-horizon
    model = flight_model(scn)
    theta0 = run(scn.replace(duration=1.0)).series.theta_hat[0]
    custom = InformationFormLeastSquares(theta0, scn.estimator.p0, model.R, model.I_w)
    planner = SlowSines()
    r = run(scn, estimator=custom, planner=planner)
    s = r.summary
    assert (s.estimator, s.planner) == ("info-form-ls", "slow-sines")
    assert scn.estimator.kind not in (s.estimator, s.planner) and scn.planner.kind not in (s.estimator, s.planner)
    # The loop used them: every sample absorbed, every command planned, their outputs recorded.
    assert custom.updates == 200 and planner.calls == 200
    np.testing.assert_array_equal(r.series.theta_hat[-1], custom.theta_)
    np.testing.assert_array_equal(r.series.n, 0.2 * np.sin(0.01 * r.series.t[:-1, None] + np.arange(4.0)))
    assert np.all(r.series.rho == 0.5)
    # The registry's RLS under the same excitation, the same seed: the same estimate to round-off.
    rls = run(scn, planner=SlowSines())
    assert rls.summary.estimator == "rls" and rls.summary.planner == "slow-sines"
    np.testing.assert_allclose(r.series.theta_hat, rls.series.theta_hat, rtol=0, atol=1e-9)
    assert np.abs(r.series.theta_hat[-1] - theta0).max() > 0.1  # and it learned something
