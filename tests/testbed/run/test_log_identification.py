"""The estimators' batch entry point equals the online filter of a run on the same samples.

A run's sensors and plant are wrapped to keep what the flight computer saw (every sample, lost
ones flagged, and every command); the log built from them alone goes through
:func:`estimators.identify_log` with a fresh estimator, and the posterior must equal the
run's estimator at the end, bit for bit (the same calls in the same order).
"""

import dataclasses

import numpy as np
import pytest

from estimators import LogIdentification, identify_log
from estimators.measurement import measurement
from testbed.config import get_scenario
from testbed.geometry import quat_to_dcm
from testbed.run import run
from testbed.run.parts import build_parts, make_estimator, noise_covariance


class KeptSensors:
    def __init__(self, sensors):
        self._sensors, self.samples = sensors, []

    def measure(self, state):
        meas = self._sensors.measure(state)
        self.samples.append(meas)
        return meas


class KeptCommands:
    def __init__(self, plant):
        self._plant, self.commands = plant, []

    def __getattr__(self, name):
        return getattr(self._plant, name)

    def step(self, nu_dot_cmd, duration):
        self.commands.append(np.array(nu_dot_cmd, dtype=float) * duration)
        return self._plant.step(nu_dot_cmd, duration)


def logged_run(scn):
    parts = build_parts(scn)
    sensors, plant = KeptSensors(parts.sensors), KeptCommands(parts.plant)
    result = run(scn, plant=plant, sensors=sensors, estimator=parts.estimator, planner=parts.planner)
    return result, parts.estimator, sensors.samples, np.array(plant.commands)


def get_truth_momentum(scn):
    """The total momentum H_N the run's estimator is told (the truth's, known from t = 0)."""
    plant = build_parts(scn).plant
    return plant.reset(scn.omega0_BN_B, scn.nu0).H_N


def log_rows(scn, samples, changes, H_N):
    """The log of rows 1..N (row 0 fixes the prior's time): what the estimator's batch entry takes."""
    rows = samples[1:]
    lost = np.array([not m.valid for m in rows])
    C_BN = np.array([quat_to_dcm(m.q_BN) for m in rows])
    H_known = np.zeros(3) if make_estimator(scn, noise_covariance(scn)).estimates_momentum else H_N
    y = np.array([measurement(C.T @ H_known, scn.model_J_B, m.omega_BN_B) for C, m in zip(C_BN, rows)])
    nu = np.array([m.nu for m in rows])
    return dict(nu=nu, y=y, dt=scn.control_dt, nu_cmd_change=changes, C_BN=C_BN, lost=lost)


SCENARIOS = [("paper-case3", None), ("case3-best", None), ("paper-case3", "rls-rate-filter"),
             ("paper-case3", "rls-unknown-H"), ("paper-case1", "gradient"), ("paper-case3", "rls-bc")]


@pytest.mark.parametrize("name,kind", SCENARIOS, ids=[f"{n}-{k or 'own'}" for n, k in SCENARIOS])
def test_batch_posterior_equals_the_online_filter_with_dropouts(name, kind):
    scn = get_scenario(name).replace(duration=40.0, plant="analytic")
    scn = scn.replace(sensors=dataclasses.replace(scn.sensors, dropout_probability=0.2))
    if kind is not None:
        scn = scn.replace(estimator=dataclasses.replace(scn.estimator, kind=kind))
    result, online, samples, changes = logged_run(scn)
    log = log_rows(scn, samples, changes, get_truth_momentum(scn))
    assert log["lost"].sum() >= 3  # the carry over lost rows is exercised
    posterior = identify_log(make_estimator(scn, noise_covariance(scn)), **log)
    np.testing.assert_array_equal(posterior.theta_hat, online.theta_)
    np.testing.assert_array_equal(posterior.theta_hat, result.summary.theta_hat)
    if online.P_ is None:
        assert posterior.P is None
    else:
        np.testing.assert_array_equal(posterior.P, online.P_)
        assert posterior.nees(result.series.theta_true) == pytest.approx(result.summary.theta_nees, rel=1e-12)
    assert posterior.n_absorbed + posterior.n_lost == len(samples) - 1
    assert posterior.covariance_repairs == result.summary.covariance_repairs
    # The Gram of the regressor's rates: what the run's own series says the estimator absorbed.
    absorbed = result.series.nu_regressor[~np.isnan(result.series.nu_regressor[:, 0])]
    np.testing.assert_allclose(posterior.regressor_gram, absorbed.T @ absorbed, rtol=1e-12)


def test_chunks_equal_one_call_and_lost_rows_carry_their_commands():
    """A log absorbed in chunks of any size (cut inside a run of lost rows too) gives the same bits
    as one call; dropping the lost rows and summing their commands into the next row gives them too."""
    scn = get_scenario("case3-best").replace(duration=30.0, plant="analytic")
    scn = scn.replace(sensors=dataclasses.replace(scn.sensors, dropout_probability=0.3))
    result, online, samples, changes = logged_run(scn)
    log = log_rows(scn, samples, changes, get_truth_momentum(scn))
    whole = identify_log(make_estimator(scn, noise_covariance(scn)), **log)
    chunked = LogIdentification(make_estimator(scn, noise_covariance(scn)), record_every=4)
    for lo, hi in [(0, 1), (1, 7), (7, 8), (8, 23), (23, len(log["y"]))]:
        chunked.absorb(log["nu"][lo:hi], log["y"][lo:hi], log["dt"], nu_cmd_change=log["nu_cmd_change"][lo:hi],
                       C_BN=log["C_BN"][lo:hi], lost=log["lost"][lo:hi])
    np.testing.assert_array_equal(chunked.posterior().theta_hat, whole.theta_hat)
    np.testing.assert_array_equal(chunked.posterior().P, whole.P)
    np.testing.assert_array_equal(chunked.posterior().regressor_gram, whole.regressor_gram)
    assert len(chunked.history_rows_) == whole.n_absorbed // 4
    # A bounded history of a log of unknown length: evenly spaced, the newest kept.
    capped = LogIdentification(make_estimator(scn, noise_covariance(scn)), record_every=1, max_history=5)
    capped.absorb(log["nu"], log["y"], log["dt"], nu_cmd_change=log["nu_cmd_change"], C_BN=log["C_BN"],
                  lost=log["lost"])
    assert 3 <= len(capped.history_rows_) <= 5 and capped.record_every >= whole.n_absorbed // 5
    absorbed_rows = np.flatnonzero(~log["lost"])  # absorbed sample m (from 1) is row absorbed_rows[m - 1]
    np.testing.assert_array_equal(capped.history_rows_,
                                  absorbed_rows[np.arange(1, len(capped.history_rows_) + 1) * capped.record_every - 1])
    # The same log with its lost rows removed: their commands and time moved into the next kept row.
    keep = ~log["lost"]
    group = np.concatenate([[0], np.cumsum(keep)[:-1]])  # the kept row each row's interval ends in
    merged_change = np.zeros((keep.sum(), changes.shape[1]))
    merged_dt = np.zeros(keep.sum())
    for j in range(len(keep)):
        if group[j] < keep.sum():
            merged_change[group[j]] += log["nu_cmd_change"][j]
            merged_dt[group[j]] += log["dt"]
    tail = identify_log(make_estimator(scn, noise_covariance(scn)), log["nu"][keep], log["y"][keep], merged_dt,
                        nu_cmd_change=merged_change, C_BN=log["C_BN"][keep])
    np.testing.assert_allclose(tail.theta_hat, whole.theta_hat, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tail.P, whole.P, rtol=1e-9, atol=0)


def test_a_log_of_the_wrong_shape_is_refused_by_name():
    scn = get_scenario("paper-case3")
    est = make_estimator(scn, noise_covariance(scn))
    with pytest.raises(ValueError, match="nu must be a"):
        identify_log(est, np.zeros((5, 3)), np.zeros((4, 3)), 1.0)
    with pytest.raises(ValueError, match="nu_cmd_change must have shape"):
        identify_log(est, np.zeros((4, 4)), np.zeros((4, 3)), 1.0, nu_cmd_change=np.zeros((4, 3)))
    with pytest.raises(ValueError, match="lost must have shape"):
        identify_log(est, np.zeros((4, 4)), np.zeros((4, 3)), 1.0, lost=np.zeros(3, dtype=bool))
