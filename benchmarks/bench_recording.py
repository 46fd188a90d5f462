"""Recording cost: one run with and without writing its Rerun recording.

Runs a scenario (paper-case1 for 1000 s by default) alone and followed by
``write_run_recording``, in alternation, ``--repeat`` times in the same process, and
reports medians: the run alone, the run plus recording, the write on its own, and the
overhead ratios. ``import rerun`` happens once per process, not once per run: it is timed
separately in a fresh interpreter (which has numpy and scipy imported already, as a run has).

    python benchmarks/bench_recording.py [--scenario paper-case1] [--duration 1000] [--repeat 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import rerun as rr

from testbed.recording import write_run_recording
from testbed.run import run
from testbed.config import get_scenario

IMPORT_PROBE = ("import time, numpy, scipy.spatial.transform; t = time.perf_counter(); "
                "import rerun, rerun.blueprint; print(time.perf_counter() - t)")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="paper-case1")
    p.add_argument("--duration", type=float, default=1000.0)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    scn = get_scenario(args.scenario).replace(duration=args.duration)
    without, with_rec, write = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.rrd"
        write_run_recording(run(scn.replace(duration=2.0)), scn, path, "warm-up")  # first-call setup, once
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            run(scn)
            without.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            result = run(scn)
            t1 = time.perf_counter()
            write_run_recording(result, scn, path, "bench")
            t2 = time.perf_counter()
            with_rec.append(t2 - t0)
            write.append(t2 - t1)
        size = path.stat().st_size
    import_s = float(subprocess.run([sys.executable, "-c", IMPORT_PROBE], capture_output=True, text=True,
                                    check=True).stdout)
    m_without, m_with, m_write = (statistics.median(x) for x in (without, with_rec, write))
    out = {
        "scenario": scn.name, "duration_s": args.duration, "repeat": args.repeat,
        "machine": platform.processor() or platform.machine(), "rerun": rr.__version__,
        "run_s": m_without, "run_and_record_s": m_with, "write_s": m_write,
        "overhead_write_over_run": m_write / m_without,
        "overhead_total_ratio": m_with / m_without - 1.0,
        "import_rerun_s": import_s, "file_bytes": size,
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"{scn.name}, {args.duration:g} s simulated, medians of {args.repeat} (rerun {rr.__version__})")
    print(f"  run alone                    {m_without:8.3f} s")
    print(f"  run + recording              {m_with:8.3f} s")
    print(f"  recording write alone        {m_write:8.3f} s   ({size / 2**20:.2f} MiB)")
    print(f"  overhead: write / run        {100 * out['overhead_write_over_run']:8.2f} %   (target <= 10 %)")
    print(f"  overhead: (run+rec)/run - 1  {100 * out['overhead_total_ratio']:8.2f} %   (includes run-to-run noise)")
    print(f"  import rerun, once/process   {import_s:8.3f} s")


if __name__ == "__main__":
    main()
