"""examples/python_api.py runs as written, and gives what the same run gives without it."""

import dataclasses
import importlib.util
from pathlib import Path

import numpy as np

from testbed.config import get_scenario
from testbed.recording import read_recording
from testbed.run import run

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "python_api.py"


def test_python_api_example_runs_the_whole_workflow(tmp_path):
    spec = importlib.util.spec_from_file_location("python_api", EXAMPLE)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    final = example.run(show_plots=False, duration_s=8.0, horizon=5, out_dir=str(tmp_path))

    scn = get_scenario("paper-case3")
    direct = run(scn.replace(duration=8.0, planner=dataclasses.replace(scn.planner, horizon=5)))
    assert final == direct.summary.param_error_norm  # the same seeded run, read back from its recording
    rec = read_recording(tmp_path / "case3-horizon.rrd")
    assert rec.properties["scenario"]["planner"]["horizon"] == 5
    np.testing.assert_array_equal(rec.scalars["estimate/axis_error_deg"][1], direct.series.axis_error_deg)
    assert (tmp_path / "axis_errors.png").is_file() and len(list(tmp_path.glob("case3-horizon_*.png"))) == 12
