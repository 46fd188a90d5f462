"""Performance measurements behind ``testbed bench`` (and ``benchmarks/bench.py``).

Everything is measured in one process run, side by side: the paper-case3 run end to end
(5000 s, MuJoCo truth, RLS, RH-NME, recording on) in a child process, whose peak resident
memory is read back with ``getrusage``; the raw ``mj_step`` cost of the same number of
physics steps on the same model and integrator; run time against duration; the RH-NME
planner against the naive reference; and the truth cross-check, re-run to show the speed-ups
left its accuracy unchanged.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from testbed.plant_mujoco import MujocoPlant
from testbed.scenarios import get_scenario


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def run_cli_child(args: list[str]) -> tuple[dict, float]:
    """Run ``python -m testbed ARGS --json`` in a child; return its summary and peak RSS [MB]."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    proc = subprocess.run([sys.executable, "-m", "testbed", *args, "--json"], capture_output=True, text=True,
                          check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"benchmark child `testbed {' '.join(args)}` failed: {proc.stderr.strip()[-400:]}")
    peak_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    # ru_maxrss of children is the maximum over all children so far: only trust a rise.
    return json.loads(proc.stdout), max(peak_kb, before) / 1024.0


def physics_floor(n_steps: int) -> float:
    """Wall time [s] of ``n_steps`` raw ``mj_step`` on the paper model, wheels spinning."""
    plant = MujocoPlant(get_scenario("paper-case3").spacecraft)
    m, d = plant.model, plant.data
    d.qvel[6:] = [0.0, 20.0, 100.0, 0.0]
    t0 = time.perf_counter()
    mujoco.mj_step(m, d, nstep=n_steps)
    return time.perf_counter() - t0


def end_to_end(duration: float, repeat: int, workdir: Path) -> dict:
    """paper-case3 with recording, against the physics floor, ``repeat`` times alternating."""
    walls, floors, rss = [], [], []
    dt = MujocoPlant(get_scenario("paper-case3").spacecraft).dt
    for i in range(repeat):
        summary, peak = run_cli_child(["run", "paper-case3", "--duration", str(duration),
                                       "--out", str(workdir / f"case3-{i}.rrd")])
        walls.append(summary["wall_s"])
        rss.append(peak)
        floors.append(physics_floor(int(round(duration / dt))))
    return {"wall_s": statistics.median(walls), "floor_s": statistics.median(floors),
            "ratio": statistics.median(walls) / statistics.median(floors), "peak_rss_mb": max(rss)}


def scaling_in_duration(durations: list[float]) -> dict:
    """Run time [s] of paper-case3 (no recording) for each duration; slope of a linear fit."""
    from testbed.runner import run

    times = {}
    for T in durations:
        times[T] = run(get_scenario("paper-case3").replace(duration=T)).summary["wall_s"]
    x, y = np.array(durations), np.array([times[T] for T in durations])
    slope, intercept = np.polyfit(x, y, 1)
    resid = float(np.max(np.abs(y - (slope * x + intercept)) / y))
    return {"run_s": {str(int(T)): times[T] for T in durations}, "s_per_sim_s": float(slope),
            "max_rel_dev_from_linear": resid}


def crosscheck_accuracy(duration: float) -> dict:
    from testbed.crosscheck import run_crosscheck

    summaries, _ = run_crosscheck(duration)
    keys = ("max_omega_err", "max_omega", "max_nu_err", "max_attitude_err", "momentum_drift_rel", "passes")
    return {start: {k: s[k] for k in keys} for start, s in summaries.items()}


def benchmark(duration: float = 5000.0, repeat: int = 1, crosscheck_duration: float = 5000.0,
              scaling_durations: tuple[float, ...] = (500.0, 1000.0, 2000.0, 5000.0)) -> dict:
    """All measurements as one JSON-ready dict (see the module docstring)."""
    out = {"machine": {"cpu": cpu_model(), "cores": os.cpu_count(), "python": platform.python_version(),
                       "mujoco": mujoco.__version__}}
    with tempfile.TemporaryDirectory() as tmp:
        e2e = end_to_end(duration, repeat, Path(tmp))
    out.update(case3_wall_s=e2e["wall_s"], physics_floor_s=e2e["floor_s"], case3_over_floor=e2e["ratio"],
               case3_peak_rss_mb=e2e["peak_rss_mb"], case3_duration_s=duration)
    out["scaling_t"] = scaling_in_duration(list(scaling_durations))
    out["crosscheck"] = crosscheck_accuracy(crosscheck_duration)
    return out
