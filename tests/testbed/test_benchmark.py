import pytest

from testbed.benchmark import (CASE3, TARGETS, basilisk_truth_seconds, in_orbit_cost, loop_overhead, meets,
                               planner_benchmark)
from testbed.config import get_scenario
from testbed.run.parts import make_plant
from tests.helpers import has_basilisk


def test_planner_benchmark_fast_and_naive_reach_the_same_cost():
    out = planner_benchmark(duration=15.0, naive_states=3, passes=1, horizons=(1, 10))
    assert out["states"] == 15 and out["naive_states"] == 3
    assert out["rh_cost_rel_diff"] <= TARGETS["rh_cost_rel_diff"][0]
    assert set(out["scaling_nc"]) == {"1", "10"}
    assert all(v > 0 for v in out["scaling_nc"].values())


def test_meets_compares_against_each_target_in_its_direction():
    good = {"rh_step_ms": 0.05, "rh_speedup": 100.0, "rh_cost_rel_diff": 1e-9, "case3_over_floor": 1.5,
            "case3_peak_rss_mb": 200.0, "case3_over_basilisk": 0.2, "loop_overhead_ms": 0.1,
            "identify_peak_rss_mb": 250.0, "inorbit_case3_ratio": 1.1}
    assert all(meets(good).values())
    bad = dict(good, rh_speedup=10.0, case3_over_floor=2.5)
    assert meets(bad) == dict(meets(good), rh_speedup=False, case3_over_floor=False)
    assert meets(dict(good, case3_over_basilisk=None))["case3_over_basilisk"] is None  # no Basilisk: not measured


def test_loop_overhead_is_the_run_less_its_own_truth():
    out = loop_overhead(CASE3, 40.0, repeat=3)
    assert out["loop_replay_exact"]  # the replayed truth ends where the run's did, bit for bit
    assert 0.0 < out["loop_truth_s"] < out["loop_wall_s"]
    assert out["loop_overhead_ms"] == pytest.approx(1e3 * (out["loop_wall_s"] - out["loop_truth_s"]) / 40)
    assert len(out["loop_overhead_all_ms"]) == 3 and out["loop_overhead_ms"] == sorted(out["loop_overhead_all_ms"])[1]
    assert make_plant(get_scenario(CASE3)).dt > make_plant(get_scenario("paper-case3")).dt


def test_basilisk_truth_is_none_without_basilisk():
    seconds = basilisk_truth_seconds(3.0)
    assert (seconds is None) == (not has_basilisk())


def test_in_orbit_cost_is_the_ratio_of_the_two_runs():
    out = in_orbit_cost(10.0, repeat=1)
    assert out["inorbit_case3_ratio"] == pytest.approx(out["inorbit_case3_wall_s"] / out["case3_best_wall_s"])
    assert out["inorbit_case3_wall_s"] > 0 and out["case3_best_wall_s"] > 0
    assert meets(dict(out, **{k: None for k in TARGETS if k != "inorbit_case3_ratio"}))["inorbit_case3_ratio"] == (
        out["inorbit_case3_ratio"] <= TARGETS["inorbit_case3_ratio"][0])


def test_identify_benchmark_identifies_its_synthetic_log_in_a_child():
    from testbed.benchmark_telemetry import identify_benchmark

    out = identify_benchmark(3000)
    assert out["identify_rows"] == 3000 and out["identify_wheels"] == 10
    assert out["identify_1e6_s"] > 0 and 50.0 < out["identify_peak_rss_mb"] < 2000.0  # the child's own memory
    assert out["identify_max_axis_error_deg"] < 0.1  # from a prior about 2 degrees off
