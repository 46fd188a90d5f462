"""Beyond the paper: true-rate reference, bias compensation, unknown H, identifiability series and CLI."""

import json
import subprocess
import sys

import numpy as np
import pytest

from estimators.identifiability import information_matrix
from testbed.run import run
from testbed.run.parts import make_plant, noise_covariance
from testbed.config import EstimatorConfig, PlannerConfig, Scenario, get_scenario

FIG18_S = 300.0


@pytest.fixture(scope="module")
def fig18_runs():
    return {name: run(get_scenario(name).replace(duration=FIG18_S))
            for name in ("paper-fig18", "paper-fig18-true-rates", "paper-fig18-bc")}


def test_regressor_gets_the_true_or_the_measured_rates(fig18_runs):
    for name, rates in (("paper-fig18", "measured"), ("paper-fig18-true-rates", "true")):
        S = fig18_runs[name].series
        assert fig18_runs[name].summary.regressor_rates == rates
        assert np.isnan(S.nu_regressor[0]).all() and not np.isnan(S.nu_regressor[1:]).any()
        diff = S.nu_regressor[1:] - S.nu[1:]
        if rates == "true":
            assert np.all(diff == 0)
        else:
            assert 1.8 < diff.std() < 2.2  # the 2 rad/s wheel-rate noise
    # Same seed, same noise, same commands (no excitation): the true-rate run differs from the
    # paper's only in the regressor and in its physics step (0.1 s against 0.01 s), which moves
    # the truth by round-off (docs/truth-model.md#the-physics-step).
    assert make_plant(get_scenario("paper-fig18-true-rates")).dt > make_plant(get_scenario("paper-fig18")).dt
    np.testing.assert_allclose(fig18_runs["paper-fig18"].series.nu, fig18_runs["paper-fig18-true-rates"].series.nu,
                               rtol=0.0, atol=1e-11)


def test_noise_in_the_regressor_shrinks_the_unexcited_axes_and_compensation_removes_it(fig18_runs):
    norms = {name: np.array(r.summary.axis_norm) for name, r in fig18_runs.items()}
    # Wheels 1 and 4 stand still: RLS with measured rates pulls a_1, a_4 toward 0 ...
    assert norms["paper-fig18"][[0, 3]].max() < 0.7
    # ... with the true rates (or compensated) they keep the prior's unit length.
    for name in ("paper-fig18-true-rates", "paper-fig18-bc"):
        np.testing.assert_allclose(norms[name][[0, 3]], 1.0, atol=0.01)
    err = {name: np.array(r.summary.axis_error_deg) for name, r in fig18_runs.items()}
    # Compensated like the true-rate reference: a_1, a_4 at the prior, a_2, a_3 within the noise.
    assert np.all(np.abs(err["paper-fig18-bc"] - err["paper-fig18-true-rates"]) < [0.1, 1.5, 0.5, 0.1])
    assert err["paper-fig18"][0] > 10 * err["paper-fig18-bc"][0]


def test_identifiability_series_match_the_information_matrix(fig18_runs):
    r = fig18_runs["paper-fig18"]
    S, scn = r.series, get_scenario("paper-fig18")
    N = int(FIG18_S)
    assert S.gram_eig.shape == S.info_min_eig.shape == (N + 1, 4)
    assert np.all(S.gram_eig[0] == 0) and np.all(np.diff(S.info_min_eig, axis=0) >= -1e-9)
    nus = S.nu[1:]
    np.testing.assert_allclose(S.gram_eig[-1], np.linalg.eigvalsh(nus.T @ nus), rtol=1e-9, atol=1e-6)
    L = information_matrix(nus.T @ nus, noise_covariance(scn), scn.spacecraft.I_w, 1.0 / scn.estimator.p0)
    assert np.isclose(S.info_min_eig[-1, 0], np.linalg.eigvalsh(L)[0], rtol=1e-9)
    # Without excitation two wheel directions are never visited: two Gram eigenvalues are round-off.
    assert S.gram_eig[-1, 1] < 1e-12 * S.gram_eig[-1, -1]
    assert r.summary.axis_error_unit_deg is not None and len(r.summary.axis_error_unit_deg) == 4


def test_tumble_with_unknown_momentum_estimates_both():
    r = run(get_scenario("tumble-unknown-H").replace(duration=100.0))
    S, s = r.series, r.summary.to_dict()
    H_true_norm = np.linalg.norm(S.H_N_hat[-1])
    assert H_true_norm > 0.5  # a tumble: |H_N| ~ 1 N m s, against the prior mean 0
    assert np.all(S.H_N_hat[0] == 0)
    assert s["H_N_error_norm"] < 0.02 * H_true_norm
    assert s["param_error_norm"] < np.linalg.norm(S.theta_error[0])
    assert s["estimator"] == "rls-unknown-H" and s["trace_P"] is not None


def test_estimator_options_are_validated():
    with pytest.raises(ValueError, match="regressor_rates"):
        EstimatorConfig(regressor_rates="noisy")
    with pytest.raises(ValueError, match="pH0"):
        EstimatorConfig(kind="rls-unknown-H", pH0=0.0)
    Scenario("x", "rh with bc", estimator=EstimatorConfig(kind="rls-bc"),
             planner=PlannerConfig(kind="receding-horizon"))
    with pytest.raises(ValueError, match="covariance"):
        Scenario("x", "rh with gradient", estimator=EstimatorConfig(kind="gradient"),
                 planner=PlannerConfig(kind="receding-horizon"))


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "testbed", *args], capture_output=True, text=True, timeout=300)


def test_cli_identifiability_of_a_scenario_and_of_its_recording(tmp_path):
    out = tmp_path / "fig18.rrd"
    r = run_cli("run", "paper-fig18", "--duration", "40", "--out", str(out))
    assert r.returncode == 0, r.stderr
    r = run_cli("identifiability", "paper-fig18", str(out), "--duration", "40", "--json")
    assert r.returncode == 0, r.stderr
    live, recorded = json.loads(r.stdout)
    assert live["samples"] == recorded["samples"] == 40
    assert live["counts"]["never"] == 6 and sum(live["counts"].values()) == 12  # wheels 1 and 4 x 3 bus axes
    assert recorded["gram_regressor_expected"] and not live["gram_regressor_expected"]
    np.testing.assert_allclose(recorded["gram_true"], live["gram_true"], rtol=1e-9, atol=1e-9)
    text = run_cli("identifiability", "paper-fig18", "paper-fig18-true-rates", "--duration", "20")
    assert text.returncode == 0, text.stderr
    assert "comparison" in text.stdout and "never" in text.stdout
    bad = run_cli("identifiability", "no-such-scenario")
    assert bad.returncode == 2 and "unknown scenario" in bad.stderr
