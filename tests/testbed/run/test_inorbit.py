"""Runs in orbit: the propagated momentum follows the truth's, the residual torque is estimated,
the in-orbit summary and series exist, and a vacuum run has none of them."""

import dataclasses

import numpy as np
import pytest

from testbed.config import get_scenario
from testbed.run.loop import run

DURATION = 120.0


@pytest.fixture(scope="module")
def in_orbit():
    return run(get_scenario("inorbit-case3-best").replace(duration=DURATION, seed=3))


def test_propagated_momentum_follows_the_truth(in_orbit):
    S = in_orbit.series
    moved = np.linalg.norm(S.H_N_true[-1] - S.H_N_true[0])
    assert moved > 1e-4  # the gravity gradient moved it
    # The filter's momentum (propagated gravity gradient + estimated offset) misses by the
    # unmodelled residual's share only: a few 1e-6 N m over 120 s.
    assert np.abs(S.H_N_predicted - S.H_N_true).max() < 2e-3 * max(1.0, moved / 1e-2)
    assert np.abs(S.H_N_predicted - S.H_N_true).max() < 0.2 * moved
    s = in_orbit.summary
    assert s.max_environment_torque == pytest.approx(np.linalg.norm(S.environment_torque_B, axis=1).max())
    assert 1e-6 < s.max_environment_torque < 1e-4
    assert s.parameters_nees_dof == 15 and s.parameters_nees > 0
    assert len(s.residual_torque_hat) == 3 and s.residual_torque_error_norm >= 0
    # The true residual in B is the scenario's constant plus its walk, within 5 sigma of the walk.
    walk = get_scenario("inorbit-case3-best").environment.residual_torque_walk
    assert np.allclose(S.residual_torque_true[-1], (6e-7, -5e-7, 4e-7), atol=5 * walk * np.sqrt(DURATION))
    assert np.all(S.residual_torque_sigma[1:] > 0)


def test_disturbance_blind_and_the_paper_method_in_orbit_record_the_environment():
    scn = get_scenario("inorbit-case3-best").replace(duration=20.0)
    blind = run(scn.replace(estimator=dataclasses.replace(scn.estimator, momentum="known", sigma_torque0=0.0,
                                                          torque_walk=0.0)))
    assert blind.summary.parameters_nees is None and blind.summary.max_environment_torque > 0
    assert np.array_equal(blind.series.H_N_predicted, np.tile(blind.series.H_N_true[0], (21, 1)))
    paper = run(get_scenario("inorbit-paper-case3").replace(duration=20.0))
    assert paper.summary.status == "completed" and paper.summary.max_environment_torque > 0


def test_vacuum_runs_have_no_in_orbit_fields():
    r = run(get_scenario("case3-best").replace(duration=5.0))
    assert r.series.H_N_true is None and r.summary.max_environment_torque is None
    assert r.summary.parameters_nees is None


def test_the_recording_shows_the_environment_the_momenta_and_the_residual_band(in_orbit, tmp_path):
    from testbed.recording import read_recording
    from testbed.recording.write import write_run_recording

    scn = get_scenario("inorbit-case3-best").replace(duration=DURATION, seed=3)
    rec = read_recording(write_run_recording(in_orbit, scn, tmp_path / "orbit.rrd", "testbed run inorbit-case3-best"))
    t, values = rec.scalars["orbit/residual_torque_x"][:2]
    S = in_orbit.series
    assert np.allclose(values[:, 1], S.residual_torque_hat[:, 0], equal_nan=True)
    assert np.allclose(values[:, 3] - values[:, 2], 6 * S.residual_torque_sigma[:, 0], equal_nan=True)
    assert np.allclose(rec.scalars["orbit/H_N_true"][1], S.H_N_true)
    assert {"orbit/environment_torque_B", "orbit/H_N_predicted", "orbit/H_N_prediction_error"} <= set(rec.scalars)


def test_the_summary_lines_name_the_in_orbit_numbers(in_orbit):
    from testbed.run.results import summary_lines

    text = "\n".join(summary_lines(in_orbit.summary.to_dict()))
    assert "max environment torque [N m]" in text and "(15 parameters)" in text and "residual torque [N m]" in text
    vacuum = "\n".join(summary_lines(run(get_scenario("case3-best").replace(duration=3.0)).summary.to_dict()))
    assert "environment" not in vacuum and "residual" not in vacuum
