"""A user's MJCF as the truth (the cross-check's targets, a six-wheel run) and a filter model
apart from the truth (the estimate goes where the model error sends it)."""

import dataclasses
import json

import numpy as np
import pytest

from testbed.cli import main
from testbed.config import EstimatorConfig, ModelConfig, get_scenario
from testbed.config.files import ScenarioFileError, scenario_from_toml
from testbed.config.mjcf import read_mjcf
from testbed.geometry import axes_from_theta, axis_angles_deg
from testbed.run import run

PYRAMID = "examples/models/pyramid_spacecraft.xml"


def test_crosscheck_validates_a_users_mjcf_with_the_same_targets(capsys):
    assert main(["crosscheck", "--mjcf", PYRAMID, "--duration", "100", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["rest"]["passes"] and out["tumble"]["passes"]
    assert out["tumble"]["H0_norm"] > 0.1 and out["rest"]["max_omega"] > 1e-4  # both starts move the bus


def test_six_wheel_scenario_file_runs_on_its_mjcf():
    scn = scenario_from_toml("examples/models/pyramid_case3.toml").replace(duration=20.0)
    result = run(scn)
    truth = read_mjcf(PYRAMID)
    assert result.summary.status == "completed" and len(result.summary.axis_error_deg) == 6
    np.testing.assert_allclose(axes_from_theta(result.series.theta_true), truth.G_B, atol=1e-15)
    # The initial estimate is the design pyramid: 0.9 to 2.9 deg from the true axes (deck and mounts).
    assert 0.8 < result.series.axis_error_deg[0].min() and result.series.axis_error_deg[0].max() < 2.9
    # Six wheels: a 3-D null space, planned by the L-BFGS path without a numerical fallback.
    assert np.abs(result.series.n).max() > 0 and result.summary.planner_fallbacks == 0


def test_a_model_error_moves_the_estimate_where_the_model_sends_it():
    """With H = 0, y = -J_m omega and J omega = -sum I_wi nu_i a_i give y = sum I_m nu_i (I_wi / I_m) J_m J^-1 a_i:
    the estimate of a_i tends to (I_w / I_m) M a_i, M = J_m J^-1. Quiet sensors and the true
    rates in the regressor let it converge in 200 s; the local gradient excites every wheel."""
    base = get_scenario("paper-case2").replace(
        estimator=EstimatorConfig(kind="rls", regressor_rates="true"), plant="analytic", duration=200.0)
    base = base.replace(sensors=dataclasses.replace(base.sensors, sigma_gyro=5e-7, sigma_wheel=0.002))
    M, I_m = np.diag([1.1, 1.0, 1.0]), 1.05e-3
    mismatched = base.replace(model=ModelConfig(J_B=tuple(map(tuple, M @ base.spacecraft.J_B_array)), I_w=I_m))
    G = base.spacecraft.G_B
    expected = (base.spacecraft.I_w / I_m) * M @ G
    errors = {}
    for label, scn in (("matched", base), ("mismatched", mismatched)):
        G_hat = axes_from_theta(run(scn).series.theta_hat[-1])
        errors[label] = (np.abs(G_hat - G).max(), np.abs(G_hat - expected).max(), axis_angles_deg(G_hat, G))
    assert errors["matched"][0] < 0.02 < errors["matched"][1]  # to the truth
    assert errors["mismatched"][1] < 0.02 < errors["mismatched"][0]  # to where the model sends it
    # The two best-excited axes: their angle error is the model's, within 0.05 deg.
    np.testing.assert_allclose(errors["mismatched"][2][1:3], axis_angles_deg(M @ G, G)[1:3], atol=0.05)


def test_model_table_in_a_scenario_file(tmp_path):
    p = tmp_path / "m.toml"
    p.write_text('base = "paper-fig18"\n[model]\nJ_B = [[11, 0, 0], [0, 20, 0], [0, 0, 60]]\n'
                 'I_w = [0.001, 0.00101, 0.00099, 0.001]\nsigma_wheel = 1.0\n')
    s = scenario_from_toml(p)
    assert s.model_J_B[0, 0] == 11 and s.spacecraft.J_B_array[0, 0] == 10  # the truth keeps its J
    assert s.model_I_w.shape == (4,) and s.model_sensors.sigma_wheel == 1.0 and s.sensors.sigma_wheel == 2.0
    for text, needle in (("I_w = [0.001, 0.001]", r"\[model\] I_w has 2 spin inertias for 4 wheels"),
                         ("J_B = [[1, 0, 0], [0, -1, 0], [0, 0, 1]]", r"\[model\] J_B: principal moments"),
                         ("sigma_gyro = -1.0", r"\[model\] sigma_gyro must be a number in \[0, 1\] rad/s"),
                         ("I_W = 0.001", "did you mean 'I_w'")):
        p.write_text(f'base = "paper-fig18"\n[model]\n{text}\n')
        with pytest.raises(ScenarioFileError, match=needle):
            scenario_from_toml(p)
