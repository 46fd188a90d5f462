"""SIGINT/SIGTERM stop a run cleanly: recording and summary written, marked interrupted."""

import json
import signal
import subprocess
import sys
import time

import pytest

from testbed.recording import read_recording


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_stops_run_and_keeps_results(tmp_path, sig):
    out = tmp_path / "r.rrd"
    for wait_s in (6.0, 15.0):  # the child must be past its imports and simulating
        proc = subprocess.Popen([sys.executable, "-m", "testbed", "run", "paper-case1", "--duration", "5000",
                                 "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(wait_s)
        proc.send_signal(sig)
        stdout, stderr = proc.communicate(timeout=120)
        if out.with_suffix(".json").exists():
            break
    assert proc.returncode == 130, stderr
    summary = json.loads(out.with_suffix(".json").read_text())
    assert summary["status"] == "interrupted"
    assert 0 < summary["completed_s"] < 5000
    rec = read_recording(out)  # raises on a corrupt or truncated file
    assert rec is not None
    assert "Traceback" not in stderr
