import json
import subprocess
import sys

import numpy as np
import pytest

from testbed.geometry import nullspace_projector, theta_from_axes
from testbed.physics.mujoco_plant import MujocoPlant
from testbed.physics.plant import PlantInstability
from testbed.run import run
from testbed.run.parts import make_estimator, make_plant, make_planner, noise_covariance
from tests.helpers import FlakyPlanner, StoppingPlant
from testbed.config import SCENARIOS, get_scenario
from testbed.config.spacecraft import PAPER, PAPER_AXES_ESTIMATE_0

SUMMARY_KEYS = {"scenario", "plant", "duration_s", "seed", "param_error_norm", "axis_error_deg",
                "max_excitation_norm", "max_bus_rate", "momentum_error_norm", "trace_P", "max_sigma", "wall_s"}


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_every_registered_scenario_runs_short_with_finite_results(name):
    scn = SCENARIOS[name]
    r = run(scn.replace(duration=20.0))
    s = r.summary.to_dict()
    assert SUMMARY_KEYS <= set(s)
    assert s["scenario"] == name and s["duration_s"] == 20.0
    for key in ("param_error_norm", "max_excitation_norm", "max_bus_rate", "momentum_error_norm"):
        assert np.isfinite(s[key]), key
    assert len(s["axis_error_deg"]) == 4 and all(np.isfinite(s["axis_error_deg"]))
    assert (s["trace_P"] is None) == (scn.estimator.kind == "gradient")
    assert (s["max_excitation_norm"] == 0.0) == (scn.planner.kind == "none")
    assert r.series.t.shape == (21,) and r.series.n.shape == (20, 4)


def test_same_seed_gives_identical_summary_and_another_seed_differs():
    scn = get_scenario("paper-case3").replace(duration=15.0, seed=3)
    a, b = run(scn).summary.to_dict(), run(scn).summary.to_dict()
    a.pop("wall_s"), b.pop("wall_s")
    assert a == b
    c = run(scn.replace(seed=4)).summary
    assert c.param_error_norm != a["param_error_norm"]


def test_analytic_plant_runs_the_same_loop():
    scn = get_scenario("paper-fig18").replace(duration=30.0)
    mj, an = run(scn), run(scn.replace(plant="analytic"))
    # Same noise, same commands: the estimates agree to the plants' agreement.
    assert np.abs(mj.series.theta_hat - an.series.theta_hat).max() < 1e-8
    assert an.summary.plant == "analytic"


def test_noise_covariance_of_paper_scenarios_is_the_papers_R():
    R = noise_covariance(get_scenario("paper-case3"))
    assert np.allclose(R, 1e-3 * np.diag([0.0290, 0.1040, 0.9040]), rtol=0, atol=5e-8)


def test_excitation_moves_bus_by_roundoff_with_true_axes_and_measurably_with_estimate():
    n = np.array([0.3, -0.5, 0.8, 0.2])
    moved = {}
    for label, G in (("true", None), ("estimate", np.array(PAPER_AXES_ESTIMATE_0).T)):
        plant = MujocoPlant(PAPER)
        Gam = nullspace_projector(plant.G_B if G is None else G)
        for _ in range(20):
            s = plant.step(-Gam @ n, 1.0)
        moved[label] = np.abs(s.omega_BN_B).max()
        assert np.abs(s.nu).max() > 0.3  # the wheels did move
    assert moved["true"] < 1e-15
    assert moved["estimate"] > 1e-4


def test_runner_truth_is_the_compiled_axes():
    r = run(get_scenario("paper-fig18").replace(duration=2.0))
    assert np.allclose(r.series.theta_true, theta_from_axes(PAPER.G_B), atol=1e-15)


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "testbed", *args], capture_output=True, text=True, timeout=300)


def test_cli_run_json_and_list(tmp_path):
    r = run_cli("run", "paper-case2", "--duration", "10", "--seed", "2", "--json", "--out", str(tmp_path / "r.rrd"))
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert SUMMARY_KEYS <= set(s) and s["seed"] == 2 and s["duration_s"] == 10.0
    listing = run_cli("list").stdout
    assert all(name in listing for name in SCENARIOS)


def test_cli_figures(tmp_path):
    r = run_cli("run", "paper-case3", "--duration", "8", "--figures", str(tmp_path), "--out", str(tmp_path / "r.rrd"))
    assert r.returncode == 0, r.stderr
    names = {p.name for p in tmp_path.glob("*.png")}
    assert {f"r_{k}.png" for k in ("bus_rate", "wheel_rates", "param_error", "param_error_norm", "axis_error", "axes",
                                   "momentum_error", "excitation", "rho", "trace_P", "max_sigma", "gram_eig")} == names
    assert f"wrote 12 figures to {tmp_path}" in r.stderr


@pytest.mark.parametrize("args, needle", [
    (("run", "no-such-scenario"), "unknown scenario"),
    (("run", "paper-case1", "--seed", "-3"), "--seed"),
    (("run", "paper-case1", "--seed", "1.5"), "--seed"),
    (("run", "paper-case1", "--plant", "bullet"), "--plant"),
    (("run", "paper-case1", "--duration", "nan"), "--duration"),
])
def test_cli_run_refuses_bad_input(args, needle):
    r = run_cli(*args)
    assert r.returncode == 2, r
    assert needle in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize("exc, status", [(KeyboardInterrupt, "interrupted"),
                                         (PlantInstability("MuJoCo warning at t = 5"), "failed: MuJoCo warning"),
                                         (np.linalg.LinAlgError("Eigenvalues did not converge"),
                                          "failed: LinAlgError at t = 5 s: Eigenvalues did not converge")])
def test_stopped_run_keeps_what_it_completed(exc, status):
    scn = get_scenario("paper-case3").replace(duration=20.0)
    r = run(scn, plant=StoppingPlant(make_plant(scn), 5.0, exc))
    assert r.summary.status.startswith(status)
    assert r.summary.completed_s == 5.0
    assert r.series.t.shape == (6,) and r.series.n.shape == (5, 4)
    assert r.series.theta_hat.shape == (6, 12) and np.all(np.isfinite(r.series.theta_hat))


@pytest.mark.parametrize("failure", ["nan", "raise"])
def test_planner_failure_falls_back_to_zero_counts_and_warns_once(failure):
    scn = get_scenario("paper-case3").replace(duration=12.0)
    flaky = FlakyPlanner(make_planner(scn, noise_covariance(scn)), failure)
    with pytest.warns(RuntimeWarning, match="planner failed") as record:
        r = run(scn, planner=flaky)
    assert len([w for w in record if "planner failed" in str(w.message)]) == 1
    assert r.summary.planner_fallbacks == 4
    assert r.series.planner_fallback.sum() == 4
    assert np.all(r.series.n[r.series.planner_fallback] == 0)
    assert np.all(np.isfinite(r.series.theta_hat))


def test_sensor_dropouts_are_skipped_by_the_filter():
    scn = get_scenario("paper-fig18").replace(duration=200.0)
    lossy = scn.replace(sensors=scn.sensors.__class__(dropout_probability=0.3))
    r = run(lossy)
    n_drop = r.summary.dropouts
    assert 40 < n_drop < 80  # 0.3 of 201 samples, +-4 sigma
    # The filter absorbed fewer samples, so it knows less.
    assert r.summary.trace_P > run(scn).summary.trace_P


def test_broken_covariance_is_repaired_and_counted():
    from estimators.rls import RecursiveLeastSquares

    class CorruptingRLS(RecursiveLeastSquares):
        def update(self, nu, y, dt=None, context=None):
            super().update(nu, y, dt, context)
            if self.n_updates_ == 5:
                self._kf.P[0, 1] += 1.0  # asymmetric and indefinite

    scn = get_scenario("paper-fig18").replace(duration=10.0)
    plain = make_estimator(scn, noise_covariance(scn))
    corrupting = CorruptingRLS(plain.theta_, plain.P_, plain.R, plain.I_w)
    r = run(scn, estimator=corrupting)
    assert r.summary.covariance_repairs == 1 and r.series.covariance_repaired[5]
    assert np.all(np.isfinite(r.series.trace_P))


def test_speed_limit_constrains_the_excitation():
    from testbed.planning import limit_excitation

    Gamma = nullspace_projector(PAPER.G_B)
    nu, D = np.array([95.0, 0.0, -20.0, 0.0]), np.zeros(4)
    n = -(1000.0 / Gamma[0, 0]) * Gamma[:, 0]  # -Gamma n adds 1000 rad/s to wheel 1 in 1 s
    limited, was = limit_excitation(n, Gamma, nu, D, 1.0, 100.0)
    assert was and np.abs(nu - Gamma @ limited).max() <= 100.0 + 1e-9
    small = 0.002 * n  # adds 2 rad/s: 97 stays below 100
    same, was = limit_excitation(small, Gamma, nu, D, 1.0, 100.0)
    assert not was and np.array_equal(same, small)
    # In a run, the local-gradient excitation (|n| = 1, which drives wheels towards ~1000 rad/s
    # unconstrained) keeps wheels 1 and 4, which D leaves alone, within a 60 rad/s limit.
    import dataclasses

    scn = get_scenario("paper-case2").replace(duration=300.0)
    scn = scn.replace(spacecraft=dataclasses.replace(scn.spacecraft, max_wheel_speed=60.0))
    r = run(scn)
    assert r.summary.excitation_limited > 0
    assert np.abs(r.series.nu[:, [0, 3]]).max() <= 60.0 + 6.0  # wheels D leaves alone; 3 sigma of noise


def test_same_seed_gives_bit_identical_series_and_recordings(tmp_path):
    from testbed.recording import read_recording, write_run_recording

    scn = get_scenario("paper-case3").replace(duration=12.0, seed=5)
    a, b = run(scn), run(scn)
    sa, sb = a.series.to_dict(), b.series.to_dict()
    assert sa.keys() == sb.keys()
    for key in sa:
        assert np.array_equal(sa[key], sb[key], equal_nan=True), key
    ra = read_recording(write_run_recording(a, scn, tmp_path / "a.rrd", "test"))
    rb = read_recording(write_run_recording(b, scn, tmp_path / "b.rrd", "test"))
    assert ra.scalars.keys() == rb.scalars.keys() and ra.scalars
    for entity, (t, v) in ra.scalars.items():
        assert np.array_equal(t, rb.scalars[entity][0]) and np.array_equal(v, rb.scalars[entity][1], equal_nan=True)
