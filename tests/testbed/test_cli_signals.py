"""Nothing lost, ever: SIGINT and SIGTERM at any moment of a command leave either the previous
complete outputs or complete new ones, never a broken file, and exit 130 without a traceback.

The moments are hit exactly with the ``TESTBED_PAUSE_AT`` hook (:func:`testbed.signals.pause_point`):
the child says ``testbed: paused at NAME`` on stderr and waits for the signal. A sweep of
timed signals covers the moments in between (imports, model build, run, final write).
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from testbed.signals import PAUSE_ENV
from testbed.recording import read_recording
from tests.helpers import strict_json_loads

ROOT = Path(__file__).resolve().parents[2]
RUN = ["run", "paper-case3", "--duration", "30", "--force"]  # --force: the previous outputs are there


def start(args, pause=None):
    env = dict(os.environ)
    env.pop(PAUSE_ENV, None)
    if pause:
        env[PAUSE_ENV] = pause
    return subprocess.Popen([sys.executable, "-m", "testbed", *map(str, args)], cwd=ROOT, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def wait_paused(proc, name, timeout_s=60.0):
    """Read stderr until the child is paused at ``name``; return what it printed so far."""
    seen, end = [], time.monotonic() + timeout_s
    while time.monotonic() < end:
        line = proc.stderr.readline()
        if not line:
            break
        seen.append(line)
        if line.strip() == f"testbed: paused at {name}":
            return "".join(seen)
    proc.kill()
    raise AssertionError(f"child never paused at {name}: {''.join(seen)}")


def finish(proc, before=""):
    stdout, stderr = proc.communicate(timeout=120)
    return proc.returncode, stdout, before + stderr


@pytest.fixture(scope="module")
def previous(tmp_path_factory):
    """A complete earlier run's recording and summary, to be found intact or replaced whole."""
    folder = tmp_path_factory.mktemp("previous")
    proc = start(["run", "paper-fig18", "--duration", "3", "--out", folder / "r.rrd"])
    code, _, err = finish(proc)
    assert code == 0 and "paused" not in err, err  # the hook is inert without its variable
    assert sorted(p.name for p in folder.iterdir()) == ["r.json", "r.rrd"]  # no temporaries left
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def with_previous(tmp_path, previous):
    for name, data in previous.items():
        (tmp_path / name).write_bytes(data)
    return tmp_path / "r.rrd"


def outputs(out: Path, previous: dict) -> str:
    """'previous' when both files are the earlier run's bytes, 'new' when both are a complete,
    consistent new pair; anything else (a broken or mixed pair, a temporary left) fails."""
    assert sorted(p.name for p in out.parent.iterdir()) == ["r.json", "r.rrd"], list(out.parent.iterdir())
    files = {p.name: p.read_bytes() for p in out.parent.iterdir()}
    if files == previous:
        return "previous"
    summary = strict_json_loads(files["r.json"].decode())
    rec = read_recording(out)  # raises on a broken file
    assert rec.kind == "run" and rec.summary == summary and summary["scenario"] == "paper-case3"
    return "new"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_during_startup_imports_leaves_the_previous_outputs(tmp_path, previous, sig):
    out = with_previous(tmp_path, previous)
    proc = start([*RUN, "--out", out], pause="imports")
    before = wait_paused(proc, "imports")
    proc.send_signal(sig)
    code, stdout, stderr = finish(proc, before)
    assert code == 130 and "testbed: interrupted" in stderr and "Traceback" not in stderr, stderr
    assert outputs(out, previous) == "previous"


def test_signal_during_the_run_writes_complete_outputs_marked_interrupted(tmp_path, previous):
    out = with_previous(tmp_path, previous)
    proc = start([*RUN, "--out", out], pause="loop")
    before = wait_paused(proc, "loop")
    proc.send_signal(signal.SIGTERM)
    code, stdout, stderr = finish(proc, before)
    assert code == 130 and "Traceback" not in stderr, stderr
    assert outputs(out, previous) == "new"
    summary = strict_json_loads(out.with_suffix(".json").read_text())
    assert summary["status"] == "interrupted" and summary["completed_s"] < 30
    assert "status interrupted" in stdout


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_during_the_final_write_is_honoured_after_it(tmp_path, previous, sig):
    out = with_previous(tmp_path, previous)
    proc = start([*RUN, "--out", out], pause="write")
    before = wait_paused(proc, "write")
    staged = [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    assert len(staged) == 1 and staged[0].startswith(".r.rrd.")  # the recording is being written
    proc.send_signal(sig)
    code, stdout, stderr = finish(proc, before)
    assert code == 130 and "testbed: interrupted" in stderr and "Traceback" not in stderr, stderr
    assert outputs(out, previous) == "new"
    assert strict_json_loads(out.with_suffix(".json").read_text())["status"] == "completed"  # it had finished


def test_signals_at_any_moment_never_break_the_outputs(tmp_path, previous):
    """A sweep from the first import to past the final write, children run side by side."""
    delays_s = (0.05, 0.8, 1.6, 2.4, 4.0)
    children = []
    for i, delay in enumerate(delays_s):
        folder = tmp_path / f"d{i}"
        folder.mkdir()
        out = with_previous(folder, previous)
        children.append((delay, out, start([*RUN, "--out", out])))
    t0 = time.monotonic()
    for delay, _, proc in children:
        time.sleep(max(0.0, t0 + delay - time.monotonic()))
        proc.send_signal(signal.SIGTERM)
    kinds = set()
    for delay, out, proc in children:
        code, stdout, stderr = finish(proc)
        kind = outputs(out, previous)
        kinds.add(kind)
        # Before the interpreter has reached testbed's handlers (its first tens of ms), SIGTERM
        # ends the process the operating system's way: nothing written, nothing printed.
        killed_early = code == -signal.SIGTERM and kind == "previous" and stderr == ""
        assert code in (0, 130) or killed_early, (delay, code, stderr)
        assert "Traceback" not in stderr, (delay, stderr)
    assert "previous" in kinds  # the earliest signals came before the run


def test_interrupted_identifiability_does_not_analyse_a_partial_run():
    proc = start(["identifiability", "paper-case3", "--duration", "30"], pause="loop")
    before = wait_paused(proc, "loop")
    proc.send_signal(signal.SIGINT)
    code, stdout, stderr = finish(proc, before)
    assert code == 130 and "run interrupted after" in stderr and "a partial run is not analysed" in stderr
    assert stdout == "" and "Traceback" not in stderr


def test_interrupted_crosscheck_records_what_it_compared(tmp_path):
    out = tmp_path / "x.rrd"
    proc = start(["crosscheck", "--duration", "30", "--out", out, "--json"], pause="loop")
    before = wait_paused(proc, "loop")
    proc.send_signal(signal.SIGTERM)
    code, stdout, stderr = finish(proc, before)
    assert code == 130 and "Traceback" not in stderr, stderr
    summaries = strict_json_loads(stdout)
    assert list(summaries) == ["rest"] and summaries["rest"]["status"] == "interrupted"
    rec = read_recording(out)
    assert rec.kind == "crosscheck" and rec.summary == summaries
    assert 2 <= len(rec.scalars["rest/error/nu"][0]) < 31
