"""The workflow layer from Python: the same refusals, files and verdicts as the command line."""

import dataclasses
import json

import numpy as np
import pytest

from testbed import api
from testbed.api.identifiability import ScenarioSource
from testbed.cli import main
from testbed.config import get_scenario
from testbed.recording import read_recording
from tests.helpers import StoppingPlant


def without_wall(path):
    summary = json.loads(path.read_text())
    assert summary.pop("wall_s") > 0
    return summary


def test_run_and_record_writes_what_testbed_run_writes(tmp_path):
    assert main(["run", "paper-case2", "--duration", "4", "--seed", "3", "--out", str(tmp_path / "cli.rrd")]) == 0
    plan = api.plan_run("paper-case2", duration=4.0, seed=3, out=tmp_path / "api.rrd")
    done = api.run_and_record(plan)
    assert (done.recording, done.summary_path) == (tmp_path / "api.rrd", tmp_path / "api.json")
    assert without_wall(tmp_path / "api.json") == without_wall(tmp_path / "cli.json")
    assert done.summary == json.loads((tmp_path / "api.json").read_text())
    rec, cli_rec = read_recording(tmp_path / "api.rrd"), read_recording(tmp_path / "cli.rrd")
    assert rec.command == cli_rec.command.replace("cli.rrd", "api.rrd")
    assert rec.command.startswith("testbed run paper-case2 --seed 3 --duration 4.0 --plant mujoco")


def test_plan_run_refuses_before_anything_is_simulated_or_written(tmp_path):
    with pytest.raises(ValueError, match=r"^--duration: "):
        api.plan_run("paper-case1", duration=-1.0, out=tmp_path / "r.rrd")
    with pytest.raises(ValueError, match="must end in .rrd"):
        api.plan_run("paper-case1", out=tmp_path / "r.txt")
    (tmp_path / "r.json").write_text("previous")
    with pytest.raises(ValueError, match=r"r.json exists; pass --force"):
        api.plan_run("paper-case1", duration=2.0, out=tmp_path / "r.rrd")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]
    # validate's plan touches nothing, not even the folders a run would create.
    plan = api.plan_run("paper-case1", duration=2.0, out=tmp_path / "new" / "r.rrd", create=False)
    assert plan.summary == tmp_path / "new" / "r.json" and not (tmp_path / "new").exists()


def test_a_scenario_built_in_python_is_planned_with_its_own_values_and_this_command(tmp_path):
    scn = get_scenario("paper-case3")
    scn = scn.replace(duration=3.0, planner=dataclasses.replace(scn.planner, horizon=4))
    plan = api.plan_run(scn, seed=7, out=tmp_path / "r.rrd")
    assert plan.scenario.planner.horizon == 4 and plan.scenario.seed == 7 and plan.scenario.duration == 3.0
    assert "testbed run" not in plan.command  # a script's run is reproduced by the script
    assert api.default_run_path(plan.scenario).as_posix() == "runs/paper-case3-seed7-3s.rrd"


def test_identifiability_of_a_run_equals_that_of_its_recording_and_a_partial_run_is_refused(tmp_path):
    (source,) = api.identifiability_sources(["paper-case2"], duration=20.0)
    assert isinstance(source, ScenarioSource) and source.scenario.duration == 20.0
    of_run = api.identifiability(source)
    api.run_and_record(api.plan_run("paper-case2", duration=20.0, out=tmp_path / "r.rrd"))
    (recording,) = api.identifiability_sources([str(tmp_path / "r.rrd")])
    of_recording = api.identifiability(recording)
    # The same true rates, from the run's arrays and from the recording's columns.
    assert of_run["counts"] == of_recording["counts"] and of_run["samples"] == of_recording["samples"]
    np.testing.assert_allclose([w["g"] for w in of_run["wheel_directions"]],
                               [w["g"] for w in of_recording["wheel_directions"]], rtol=1e-9)
    (fresh,) = api.identifiability_sources(["paper-case2"], duration=20.0)  # parts run once: new ones
    stopped = ScenarioSource(fresh.scenario, dataclasses.replace(
        fresh.parts, plant=StoppingPlant(fresh.parts.plant, 5.0, KeyboardInterrupt())))
    with pytest.raises(api.PartialRun, match="run interrupted after 5 s; a partial run is not analysed") as e:
        api.identifiability(stopped)
    assert e.value.status == "interrupted"


def test_crosscheck_report_holds_the_table_the_json_and_the_verdict(tmp_path):
    report = api.crosscheck(2.0, out=tmp_path / "cc.rrd")
    assert report.passes and report.completed and report.recording == tmp_path / "cc.rrd"
    assert report.text.splitlines()[0] == "MuJoCo truth vs analytic twin over 2 s"
    assert json.loads(report.json()) == read_recording(tmp_path / "cc.rrd").summary
    with pytest.raises(ValueError, match="give --mjcf or --spacecraft, not both"):
        api.crosscheck(2.0, mjcf="examples/models/pyramid_spacecraft.xml", spacecraft="paper")
    with pytest.raises(ValueError, match="cc.rrd exists; pass --force"):
        api.crosscheck(2.0, out=tmp_path / "cc.rrd")
