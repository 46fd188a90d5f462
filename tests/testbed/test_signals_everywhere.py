"""Signals from the first instruction to the last: a signal during the imports exits 130 (one
that arrives while an extension module loads is delivered once it is loaded: no ImportError,
no exit by SIGINT); any error after a signal exits 130; SIGHUP stops a command as SIGTERM does."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

import testbed.cli
from testbed.cli import main
from testbed.recording import read_recording
from testbed.signals import INTERRUPT_SIGNALS, PAUSE_ENV, interrupts_held

ROOT = Path(__file__).resolve().parents[2]


@settings(max_examples=4, deadline=None)
@given(sig=st.sampled_from(INTERRUPT_SIGNALS), delay_s=st.floats(0.2, 1.5))
def test_a_signal_during_the_imports_exits_130_without_a_traceback(sig, delay_s):
    """Through the imports of NumPy and MuJoCo (extension modules: the signal waits until one is
    loaded) and the pure-Python ones (interrupted where they are)."""
    proc = subprocess.Popen([sys.executable, "-m", "testbed", "validate", "paper-fig18"], cwd=ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    time.sleep(delay_s)
    sent = time.monotonic()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode in (130, 0) and "Traceback" not in err, (proc.returncode, err)  # 0: done before it
    assert proc.returncode == 0 or time.monotonic() - sent < 5.0  # a loaded machine; 0.1-0.3 s on an idle one


def test_an_error_a_library_makes_of_the_interrupt_exits_130(monkeypatch, capsys):
    def interrupted_then_broken(args):
        with interrupts_held():
            os.kill(os.getpid(), signal.SIGTERM)  # held, then honoured as the block ends ...
            time.sleep(0.01)
            raise AssertionError("what Dask's close says when interrupted")  # ... but a library raised first

    monkeypatch.setitem(testbed.cli.COMMANDS, "list", interrupted_then_broken)
    assert main(["list"]) == 130
    assert capsys.readouterr().err.strip() == "testbed: interrupted"


def test_sighup_stops_a_run_like_sigterm(tmp_path):
    env = dict(os.environ, **{PAUSE_ENV: "loop"})
    out = tmp_path / "r.rrd"
    proc = subprocess.Popen([sys.executable, "-m", "testbed", "run", "paper-fig18", "--duration", "100", "--out",
                             str(out), "--quiet"], cwd=ROOT, env=env, text=True, stderr=subprocess.PIPE,
                            stdout=subprocess.PIPE)
    while proc.stderr.readline().strip() != "testbed: paused at loop":
        assert proc.poll() is None
    proc.send_signal(signal.SIGHUP)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert read_recording(out).summary["status"] == "interrupted"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json", "r.rrd"]
