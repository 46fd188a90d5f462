"""The estimators of the wheel rates (rate-filtered RLS, the joint filter of axes and rates) in closed
loop on the MuJoCo truth: rates, consistency, every direction learned."""

import dataclasses

import numpy as np
import pytest

from estimators.axes_rates_ekf import AxesRatesEKF
from estimators.rate_filtered_rls import RateFilteredRLS
from testbed.analysis.identifiability_report import analyse_run
from testbed.config import get_scenario
from testbed.run import run
from testbed.run.parts import make_estimator, make_planner, noise_covariance


class KeepsRates:
    """The scenario's own estimator, keeping its rate estimate and covariance after every update."""

    def __init__(self, estimator):
        assert isinstance(estimator, (RateFilteredRLS, AxesRatesEKF))
        self._estimator, self.kept = estimator, []

    def __getattr__(self, name):
        return getattr(self._estimator, name)

    def update(self, nu, y, dt=None, context=None):
        self._estimator.update(nu, y, dt, context)
        self.kept.append((self._estimator.nu_hat_, self._estimator.P_nu_))


def rate_errors(scn):
    est = KeepsRates(make_estimator(scn, noise_covariance(scn)))
    r = run(scn, estimator=est)
    absorbed = ~np.isnan(r.series.nu_regressor[:, 0])
    err = np.array([nu for nu, _ in est.kept]) - r.series.nu[absorbed]
    sigma = np.array([np.sqrt(np.diag(P)) for _, P in est.kept])
    nees = np.array([e @ np.linalg.solve(P, e) for e, (_, P) in zip(err, est.kept)])
    return r, err, sigma, nees


def with_drive_faults(scn, sigma_drive):
    """Coulomb and viscous friction, a torque and a speed limit, and the filter told the drive error."""
    sc = dataclasses.replace(scn.spacecraft, wheel_coulomb_friction=1e-4, wheel_viscous_friction=1e-6,
                             max_wheel_torque=0.05, max_wheel_speed=300.0)
    return scn.replace(spacecraft=sc, estimator=dataclasses.replace(scn.estimator, sigma_drive=sigma_drive))


def with_kind(scn, kind):
    return scn.replace(estimator=dataclasses.replace(scn.estimator, kind=kind))


@pytest.mark.parametrize("kind", ["rls-rate-filter", "ekf-axes-rates"])
@pytest.mark.parametrize("faults", [False, True], ids=["exact drive", "friction and limits"])
def test_rate_filter_error_lies_inside_its_own_3_sigma(faults, kind):
    scn = with_kind(get_scenario("case3-best").replace(duration=400.0), kind)
    if faults:
        # sigma_drive from the rule of estimators.rate_filter for a persistent drive error b:
        # (2 b^2 sigma_wheel / dt)^(1/3), b = 1e-4 rad/s^2 (the drive errors seen with this friction).
        scn = with_drive_faults(scn, (2 * 1e-4**2 * scn.sensors.sigma_wheel / scn.control_dt) ** (1 / 3))
    r, err, sigma, nees = rate_errors(scn)
    assert r.summary.status == "completed"
    assert np.mean(np.abs(err) <= 3 * sigma) >= 0.99
    # Normalized error squared of the n = 4 rates: about n when the filter is consistent.
    assert 0.5 * 4 <= nees[20:].mean() <= 1.5 * 4
    # The rates are known far better than the tachometers' 2 rad/s.
    assert np.sqrt(np.mean(err[50:] ** 2)) < 0.2 * scn.sensors.sigma_wheel


@pytest.mark.parametrize("kind", ["rls-rate-filter", "ekf-axes-rates"])
def test_summary_nees_is_the_direct_computation(kind):
    scn = with_kind(get_scenario("case3-best").replace(duration=60.0), kind)
    est = make_estimator(scn, noise_covariance(scn))
    s = run(scn, estimator=est).summary
    e = np.array(s.theta_hat) - np.array(s.theta_true)
    assert s.theta_nees == pytest.approx(float(e @ np.linalg.inv(est.P_) @ e), rel=1e-9)
    assert run(get_scenario("paper-case1").replace(duration=5.0)).summary.theta_nees is None  # no covariance


def test_case3_best_learns_all_twelve_combinations_within_the_bus_rate():
    scn = get_scenario("case3-best").replace(duration=1500.0)
    r = run(scn)
    analysis = analyse_run(r, scn)
    assert analysis["counts"] == {"learned": 12, "weak": 0, "never": 0}
    assert r.summary.max_bus_rate <= 0.02 and r.summary.max_excitation_norm <= 0.3 * (1 + 1e-12)
    # The paper's RLS on the same problem leaves combinations unlearned (the direction null motion misses).
    paper = get_scenario("paper-case3").replace(duration=1500.0)
    assert analyse_run(run(paper), paper)["counts"]["learned"] < 12


def test_friction_and_limits_degrade_the_identification_by_less_than_ten_percent():
    """With the drive faults and sigma_drive from the rule, case3-best's final error stays within
    10 % (+ 0.005) of the exact drive's (measured, seed 0, 1500 s: 0.0935 against 0.0928)."""
    scn = get_scenario("case3-best").replace(duration=1500.0)
    exact = run(scn).summary
    faulty = run(with_drive_faults(scn, (2 * 1e-4**2 * scn.sensors.sigma_wheel / scn.control_dt) ** (1 / 3))).summary
    assert faulty.status == "completed"
    assert faulty.param_error_norm <= 1.1 * exact.param_error_norm + 0.005
    assert max(faulty.axis_error_deg) <= 1.1 * max(exact.axis_error_deg) + 0.5


def test_the_joint_filter_keeps_the_planner_on_the_newton_path_and_its_axes_consistent():
    # information = "rates": the planner keeps its information from the rates it is given where
    # the joint filter's P no longer has the Kronecker form; every plan must stay on that path.
    scn = with_kind(get_scenario("case3-best").replace(duration=600.0), "ekf-axes-rates")
    planner = make_planner(scn, noise_covariance(scn))
    horizon = getattr(planner, "inner", planner)  # the receding horizon inside the dither
    solvers, plan = [], horizon.plan

    def counted_plan(*args):
        n = plan(*args)
        solvers.append(horizon.last_result_.solver)
        return n

    horizon.plan = counted_plan
    r = run(scn, planner=planner)
    assert r.summary.status == "completed" and r.summary.planner_fallbacks == 0
    assert len(solvers) == 600 and set(solvers) == {"newton"}
    # One run's NEES of 12 parameters: chi2(12), inside its two-sided 99.9 % interval.
    assert 1.93 <= r.summary.theta_nees <= 34.8
    assert r.summary.param_error_norm < 0.5 * np.linalg.norm(np.array(scn.estimator.theta0).ravel()
                                                             - np.array(r.summary.theta_true))
