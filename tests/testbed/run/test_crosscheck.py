import json
import subprocess
import sys

import pytest

from testbed.run.crosscheck import TARGETS, run_crosscheck


def test_crosscheck_meets_targets_on_a_short_run():
    summaries, traces = run_crosscheck(60.0)
    assert set(summaries) == {"rest", "tumble"}
    for start, s in summaries.items():
        assert s["passes"], (start, s)
        assert s["max_omega"] > 1e-3  # the bus really moved
        assert s["max_omega_err"] <= TARGETS["max_omega_err_rel"] * s["max_omega"]
        assert s["max_nu_err"] <= TARGETS["max_nu_err"]
        assert s["max_attitude_err"] <= TARGETS["max_attitude_err"]
        assert len(traces[start].t) == 61
    assert summaries["rest"]["H0_norm"] == 0.0
    assert summaries["tumble"]["H0_norm"] > 0.1
    assert summaries["tumble"]["momentum_drift_rel"] <= TARGETS["momentum_drift_rel_tumble"]


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "testbed", *args], capture_output=True, text=True, timeout=300)


def test_cli_crosscheck_json():
    r = run_cli("crosscheck", "--duration", "5", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    for start in ("rest", "tumble"):
        for key in ("max_omega_err", "max_omega", "max_nu_err", "max_attitude_err", "momentum_drift_rel"):
            assert isinstance(out[start][key], float)


@pytest.mark.parametrize("value", ["-1", "0", "nan", "abc", "inf"])
def test_cli_refuses_bad_duration(value):
    r = run_cli("crosscheck", "--duration", value)
    assert r.returncode == 2
    assert "--duration" in r.stderr and "Traceback" not in r.stderr
