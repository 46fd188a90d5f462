from testbed.benchmark import TARGETS, meets, planner_benchmark


def test_planner_benchmark_fast_and_naive_reach_the_same_cost():
    out = planner_benchmark(duration=15.0, naive_states=3, passes=1, horizons=(1, 10))
    assert out["states"] == 15 and out["naive_states"] == 3
    assert out["rh_cost_rel_diff"] <= TARGETS["rh_cost_rel_diff"][0]
    assert set(out["scaling_nc"]) == {"1", "10"}
    assert all(v > 0 for v in out["scaling_nc"].values())


def test_meets_compares_against_each_target_in_its_direction():
    good = {"rh_step_ms": 0.05, "rh_speedup": 100.0, "rh_cost_rel_diff": 1e-9, "case3_over_floor": 1.5,
            "case3_peak_rss_mb": 200.0}
    assert all(meets(good).values())
    bad = dict(good, rh_speedup=10.0, case3_over_floor=2.5)
    assert meets(bad) == dict(meets(good), rh_speedup=False, case3_over_floor=False)
