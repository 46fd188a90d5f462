"""``testbed bench``'s identification of a long telemetry log: 10^6 samples of 10 wheels.

A synthetic log (:func:`write_synthetic_log`: its own seeded axes, wheel rates and sensor
noise, the bus reacting to the wheels at zero total momentum) is written block by block, then
``testbed identify`` runs on it in a child process, whose wall time, CPU time and peak resident
memory are reported with the largest axis error it reached. The peak is the child's own
``VmHWM`` (Linux), read by the child as it ends: ``getrusage`` and ``wait4`` count a child's
memory before its ``exec``, which is the parent's (several hundred MB inside ``testbed bench``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from testbed.telemetry import EstimatorSettings, Layout, Rows, TelemetryHeader, write_log
from testbed.telemetry.files import ROW_GROUP

#: ``testbed`` with its arguments in-process, then the peak memory [kB] of this process alone.
CHILD = ("import sys\nfrom testbed.cli import main\ncode = main(sys.argv[1:])\n"
         "peak = [l.split()[1] for l in open('/proc/self/status') if l.startswith('VmHWM:')]\n"
         "print('peak_kb', peak[0] if peak else '', file=sys.stderr)\nsys.exit(code)")
N_WHEELS = 10
J_B = np.diag([40.0, 45.0, 50.0])  # [kg m^2]
I_W = 0.02  # [kg m^2]
SIGMA_GYRO, SIGMA_WHEEL = 2e-5, 0.05  # [rad/s]


def write_synthetic_log(path: Path, n_rows: int, seed: int = 0) -> np.ndarray:
    """A Parquet log of ``n_rows`` samples at 1 Hz of a 10-wheel spacecraft, written in row groups
    (memory does not grow with ``n_rows``); returns the true axes ``theta`` (30,)."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(N_WHEELS, 3))
    A /= np.linalg.norm(A, axis=1, keepdims=True)  # true axes, rows
    theta0 = A + 0.03 * rng.normal(size=A.shape)  # the prior: about 2 degrees off
    periods, phases = rng.uniform(80.0, 400.0, N_WHEELS), rng.uniform(0, 2 * np.pi, N_WHEELS)
    header = TelemetryHeader(n_wheels=N_WHEELS, J_B=J_B, I_w=np.full(N_WHEELS, I_W), theta0=theta0.ravel(),
                             P0=0.01 * np.eye(3 * N_WHEELS), sigma_gyro=np.full(3, SIGMA_GYRO),
                             sigma_wheel=SIGMA_WHEEL, H_N=np.zeros(3),
                             estimator=EstimatorSettings(kind="rls", R_wheel_model="axes"),
                             source=f"testbed.benchmark_telemetry seed {seed}")
    J_inv_h = np.linalg.solve(J_B, I_W * A.T)  # omega = -J^-1 I_w G nu at zero total momentum (eq. 1)

    def blocks():
        for first in range(0, n_rows, ROW_GROUP):
            t = np.arange(first, min(first + ROW_GROUP, n_rows), dtype=float)
            nu = 50.0 * np.sin(2 * np.pi * t[:, None] / periods + phases)
            omega = -nu @ J_inv_h.T
            yield Rows(first, t, omega + SIGMA_GYRO * rng.normal(size=omega.shape),
                       nu + SIGMA_WHEEL * rng.normal(size=nu.shape), None, None, np.zeros(len(t)))

    with open(path, "wb") as f:
        write_log(f, "parquet", header, Layout(has_attitude=False, has_commands=False, has_lost=True), blocks())
    return A.ravel()


def identify_benchmark(n_rows: int = 10**6) -> dict:
    """Wall time [s] and peak RSS [MB] of ``testbed identify`` on a synthetic ``n_rows`` log."""
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "synthetic.parquet"
        theta = write_synthetic_log(log, n_rows)
        errors = Path(tmp) / "stderr.txt"
        start = time.perf_counter()
        with open(errors, "w") as err:
            proc = subprocess.Popen([sys.executable, "-c", CHILD, "identify", str(log), "--json", "--quiet"],
                                    stdout=subprocess.PIPE, stderr=err, text=True)
            out = proc.stdout.read()
            _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            raise RuntimeError(f"benchmark child `testbed identify` failed: {errors.read_text().strip()[-400:]}")
        report = json.loads(out)
        peak = [line.split()[1:] for line in errors.read_text().splitlines() if line.startswith("peak_kb")]
    peak_mb = float(peak[-1][0]) / 1024.0 if peak and peak[-1] else usage.ru_maxrss / 1024.0  # no /proc: an upper bound
    theta_hat = np.array(report["theta_hat"]).reshape(-1, 3)
    cos = np.sum(theta_hat * theta.reshape(-1, 3), axis=1) / np.linalg.norm(theta_hat, axis=1)
    return {"identify_rows": n_rows, "identify_wheels": N_WHEELS, "identify_1e6_s": wall,
            "identify_cpu_s": usage.ru_utime + usage.ru_stime, "identify_peak_rss_mb": peak_mb,
            "identify_max_axis_error_deg": float(np.degrees(np.arccos(np.clip(cos, -1, 1))).max())}
