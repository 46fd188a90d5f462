"""Signals from the first instruction to the last: a signal during an import is delivered once
the import is done (the module whole, no ImportError); any error after a signal exits 130;
SIGHUP stops a command as SIGTERM does."""

import importlib
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

import testbed.cli
from testbed.cli import main
from testbed.recording import read_recording
from testbed.signals import INTERRUPT_SIGNALS, PAUSE_ENV, install_interrupt_handlers, interrupts_held, restore_handlers

ROOT = Path(__file__).resolve().parents[2]


@settings(max_examples=12, deadline=None)
@given(sig=st.sampled_from(INTERRUPT_SIGNALS), before_s=st.floats(0, 0.05), after_s=st.floats(0, 0.1))
def test_a_signal_during_an_import_arrives_after_it_and_the_module_is_whole(tmp_path_factory, sig, before_s,
                                                                          after_s):
    folder = tmp_path_factory.mktemp("mod")
    name = f"signalled_{folder.name}"
    (folder / f"{name}.py").write_text(textwrap.dedent(f"""
        import os, signal, time
        time.sleep({before_s})
        os.kill(os.getpid(), {int(sig)})
        time.sleep({after_s})
        WHOLE = True
    """))
    sys.path.insert(0, str(folder))
    previous = install_interrupt_handlers()
    try:
        with pytest.raises(KeyboardInterrupt):
            try:
                module = importlib.import_module(name)
            finally:
                imported = time.monotonic()
            time.sleep(1.0)  # the signal must come now, within a second
        assert module.WHOLE and time.monotonic() - imported < 1.0
    finally:
        restore_handlers(previous)
        sys.path.remove(str(folder))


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
