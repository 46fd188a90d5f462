"""Exit codes: what can be refused before any work is refused up front, exit 2, one line.

Each command is run in-process with the simulation, the cluster and the writers replaced by
traps, so a refusal that came late (after a run or a cluster start) fails the test.
"""

import pathlib

import pytest

import testbed.api.runs
import testbed.campaign.cluster
import testbed.run
from testbed.cli import main


def trap(*args, **kwargs):
    raise AssertionError("reached work that a refusal up front should have prevented")


@pytest.fixture
def traps(monkeypatch):
    monkeypatch.setattr(testbed.run, "run", trap)
    monkeypatch.setattr(testbed.api.runs, "run", trap)  # bound when the workflow layer was imported
    monkeypatch.setattr(testbed.campaign.cluster, "dask_client", trap)


def refused(capsys, *argv):
    code = main([*map(str, argv)])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("testbed: error: "), err
    return lines[0]


def refused_by_the_parser(capsys, *argv):
    """argparse's refusal: usage, then the error naming the option; exit 2."""
    with pytest.raises(SystemExit) as e:
        main([*map(str, argv)])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "Traceback" not in err, err
    return err.strip().splitlines()[-1]


def test_unreadable_scenario_file(tmp_path, capsys, traps, monkeypatch):
    path = tmp_path / "s.toml"
    path.write_text('base = "paper-case1"\n')
    real = pathlib.Path.read_bytes

    def denied(self):
        if self == path:
            raise PermissionError(13, "Permission denied")
        return real(self)

    monkeypatch.setattr(pathlib.Path, "read_bytes", denied)
    assert "cannot be read: Permission denied" in refused(capsys, "run", path)
    (tmp_path / "d.toml").mkdir()
    assert "is a directory" in refused(capsys, "validate", tmp_path / "d.toml")


@pytest.mark.parametrize("name, needle", [("x" * 300, "name has 300 characters; at most 150 are allowed"),
                                          ("../../x", "name = '../../x' is not a safe file name"),
                                          ("a/b", "name = 'a/b' is not a safe file name")])
def test_long_and_unsafe_names_are_refused_before_the_run(tmp_path, capsys, traps, name, needle):
    path = tmp_path / "s.toml"
    path.write_text(f'base = "paper-case1"\nname = "{name}"\n')
    assert needle in refused(capsys, "run", path)


def test_bad_figures_path_is_refused_before_the_run(tmp_path, capsys, traps):
    (tmp_path / "file").write_text("x")
    line = refused(capsys, "run", "paper-case1", "--figures", tmp_path / "file", "--out", tmp_path / "r.rrd")
    assert "exists and is not a directory" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_summary_path_beside_the_recording_is_checked_before_the_run(tmp_path, capsys, traps):
    (tmp_path / "r.json").mkdir()
    assert "r.json is a directory" in refused(capsys, "run", "paper-case1", "--out", tmp_path / "r.rrd")


def test_export_model_paths(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    (tmp_path / "dir.xml").mkdir()
    assert "must end in .xml" in refused(capsys, "export-model", "paper", tmp_path / "m.txt")
    assert "is a directory" in refused(capsys, "export-model", "paper", tmp_path / "dir.xml")
    assert "file is not a directory" in refused(capsys, "export-model", "paper", tmp_path / "file" / "m.xml")
    assert "unknown spacecraft preset" in refused(capsys, "export-model", "iss", tmp_path / "m.xml")
    assert main(["export-model", "paper", str(tmp_path / "m.xml")]) == 0
    assert (tmp_path / "m.xml").read_text().startswith("<mujoco")
    (tmp_path / "m.xml").write_text("mine")
    assert "m.xml exists; pass --force" in refused(capsys, "export-model", "paper", tmp_path / "m.xml")
    assert (tmp_path / "m.xml").read_text() == "mine"
    assert main(["export-model", "paper", str(tmp_path / "m.xml"), "--force"]) == 0
    assert (tmp_path / "m.xml").read_text().startswith("<mujoco")


def test_campaign_refusals_come_before_the_cluster(tmp_path, capsys, traps):
    path = tmp_path / "c.toml"
    path.write_text('scenarios = ["paper-case1"]\nruns = 1\nseed = 0\nduration = 20\n')
    (tmp_path / "file").write_text("x")
    assert "exists and is not a directory" in refused(capsys, "campaign", path, "--out", tmp_path / "file")
    assert "argument --workers: must be an integer in [1, 1024]" in refused_by_the_parser(capsys, "campaign", path,
                                                                                            "--workers", "0")
    path.write_text('scenarios = ["paper-case1"]\nruns = 1\nseed = 0\nduration = 20.5\n')
    assert "duration = 20.5 s must be a whole number of control_dt = 1 s" in refused(capsys, "campaign", path)
    # A scenario file whose every run would fail at its start.
    (tmp_path / "v.toml").write_text('base = "paper-case1"\n[wheels]\nviscous_friction = 10.0\n')
    path.write_text('scenarios = ["v.toml"]\nruns = 1\nseed = 0\n')
    assert "scenario v: [wheels] viscous_friction = 10 N m s/rad" in refused(capsys, "campaign", path)


def test_compare_never_replaces_an_input(tmp_path, capsys):
    a, b = tmp_path / "a.rrd", tmp_path / "b.rrd"
    for p in (a, b):
        assert main(["run", "paper-fig18", "--duration", "2", "--out", str(p)]) == 0
    before = b.read_bytes()
    capsys.readouterr()
    assert "is also an input" in refused(capsys, "compare", a, b, "--out", b)
    assert b.read_bytes() == before
    assert main(["compare", str(a), str(b), "--out", str(tmp_path / "c.rrd")]) == 0


def test_identifiability_checks_every_source_before_the_first_run(tmp_path, capsys, traps):
    assert "unknown scenario 'nope'" in refused(capsys, "identifiability", "paper-case3", "nope")
    assert "no such recording file" in refused(capsys, "identifiability", "paper-case3", tmp_path / "x.rrd")


def test_overrides_name_the_flag(capsys, traps):
    assert refused(capsys, "run", "paper-case1", "--duration", "2.5").startswith(
        "testbed: error: --duration: duration = 2.5 s must be a whole number of control_dt = 1 s")
    assert "--duration: duration must be a number in [0.01, 1e7] s" in refused(capsys, "validate", "paper-case1",
                                                                                 "--duration", "1e9")
    assert "argument --seed: must be an integer >= 0" in refused_by_the_parser(capsys, "run", "paper-case1",
                                                                               "--seed", "-1")
    assert "--seed: seed must be an integer in [0, 9223372036854775807]" in refused(capsys, "run", "paper-case1",
                                                                                     "--seed", str(2**63))


def test_a_closed_stdout_ends_quietly():
    """`testbed list | head -0`: the reader has gone; no error text, the SIGPIPE exit status."""
    import os
    import subprocess
    import sys

    read_end, write_end = os.pipe()
    os.close(read_end)
    r = subprocess.run([sys.executable, "-m", "testbed", "list"], stdout=write_end, stderr=subprocess.PIPE, text=True,
                       cwd=pathlib.Path(__file__).resolve().parents[2], timeout=60)
    os.close(write_end)
    assert (r.returncode, r.stderr) == (141, "")
