"""Another simulator's log: the shipped Basilisk log (examples/telemetry/) identifies to its checked-in
result, its axes to a hundredth of a degree from a 2-degree misalignment with a NEES inside its
band; with Basilisk installed, the example script writes that same log again."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from testbed.api.telemetry import identify_log_file
from testbed.geometry import axes_from_theta, axis_angles_deg
from testbed.telemetry import open_log, read_truth
from tests.helpers import has_basilisk

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "examples" / "telemetry"
LOG, TRUTH = SHIPPED / "basilisk_pyramid.parquet", SHIPPED / "basilisk_pyramid.truth.toml"


def test_the_shipped_basilisk_log_identifies_to_its_expected_result(tmp_path):
    expected = json.loads((SHIPPED / "basilisk_pyramid.expected.json").read_text())
    report = identify_log_file(LOG, truth=TRUTH, out=tmp_path / "id.rrd").report
    assert report["estimator"] == "rls" and report["rows"] == 601
    assert (report["samples_absorbed"], report["samples_lost"]) == (expected["samples_absorbed"],
                                                                     expected["samples_lost"])
    np.testing.assert_allclose(report["theta_hat"], expected["theta_hat"], rtol=1e-10, atol=0)
    np.testing.assert_allclose(report["P"], expected["P"], rtol=1e-8, atol=1e-20)
    truth = report["truth"]
    # The prior (the nominal pyramid) is off by 1 to 3 degrees; the log brings each axis within 0.05.
    prior_error = axis_angles_deg(axes_from_theta(open_log(LOG).header.theta0),
                                  axes_from_theta(read_truth(TRUTH, 4).theta))
    assert prior_error.min() > 0.9 and max(truth["axis_error_deg"]) < 0.05
    low, high = truth["nees_band_95"]
    assert low <= truth["theta_nees"] <= high
    assert "no commanded accelerations" in report["notes"][0]


@pytest.mark.skipif(not has_basilisk(), reason="needs the basilisk extra")
def test_the_example_script_writes_the_shipped_log_again(tmp_path):
    sys.path.insert(0, str(ROOT / "examples"))
    try:
        import basilisk_telemetry
    finally:
        sys.path.pop(0)
    log, truth = basilisk_telemetry.write(tmp_path, 600, 7)
    new, old = list(open_log(log).chunks())[0], list(open_log(LOG).chunks())[0]
    for name in ("t", "omega_BN_B", "nu", "q_BN", "lost"):
        np.testing.assert_allclose(getattr(new, name), getattr(old, name), rtol=1e-9, atol=1e-12, err_msg=name)
    assert truth.read_text() == TRUTH.read_text()
