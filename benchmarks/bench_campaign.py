"""Campaign throughput on local Dask clusters: runs per minute, parallel efficiency, worker memory.

Runs the campaign file (default: the paper's three methods, ``examples/campaign_paper_methods.toml``)
with ``--runs`` runs per scenario of ``--duration`` seconds, once per worker count, each on a
fresh local cluster into a temporary directory. Throughput counts from the first submission
to the consolidated tables (cluster start and the workers' imports are timed apart);
efficiency is ``throughput(n) / (n throughput(1))``; utilisation is the summed run time over
``n`` times the campaign's wall time (what Dask's side costs, independent of how fast each
run is); memory is each worker process's peak resident set. Other load on the machine
slows the runs: the 1-minute load average is reported beside each measurement.

The extrapolation to the file's own size (``runs`` x scenarios at its duration, by default
100 x 3 x 5000 s) scales the measured mean run time per scenario linearly with duration and
divides by the measured throughput gain: an estimate, not a measurement.
``--runs 100 --duration 5000`` measures that campaign instead (hours).

    python benchmarks/bench_campaign.py [--campaign FILE] [--runs 8] [--duration 500]
                                        [--workers 1 2] [--repeat 1] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import tempfile
import time

import numpy as np
import pyarrow.parquet as pq

from testbed.campaign.cluster import dask_client
from testbed.campaign.execute import run_campaign
from testbed.campaign.spec import campaign_from_toml


def peak_rss_bytes() -> int:
    """Peak resident set of the calling process (Linux reports kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def warm_up() -> None:
    """Import what a run needs, so that the timed campaign measures runs, not imports."""
    import testbed.campaign.execute  # noqa: F401


def measure(campaign, workers: int) -> dict:
    load_before = os.getloadavg()[0]
    t0 = time.perf_counter()
    with dask_client(workers=workers, dashboard=False) as client, tempfile.TemporaryDirectory() as out:
        client.run(warm_up)
        t1 = time.perf_counter()
        outcome = run_campaign(campaign, out, client)
        wall = time.perf_counter() - t1
        rss = sorted(client.run(peak_rss_bytes).values())
        summary = pq.read_table(outcome.summary_path)
    run_wall: dict[str, list[float]] = {}
    for name, w in zip(summary["scenario"].to_pylist(), summary["wall_s"].to_pylist()):
        run_wall.setdefault(name, []).append(w)
    return {"workers": workers, "runs": outcome.total, "failed": outcome.failed,
            "cluster_start_s": t1 - t0, "campaign_wall_s": wall, "runs_per_min": 60 * outcome.total / wall,
            # Busy fraction of the workers: below 1 is scheduling, transfer and tail idle time.
            "worker_utilisation": sum(summary["wall_s"].to_pylist()) / (workers * wall),
            "peak_rss_per_worker_MiB": [r / 2**20 for r in rss],
            "mean_run_wall_s": {k: statistics.mean(v) for k, v in run_wall.items()},
            # Other work on the machine slows the workers: the 1-minute load before and after.
            "load_average": [load_before, os.getloadavg()[0]]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--campaign", default="examples/campaign_paper_methods.toml")
    p.add_argument("--runs", type=int, default=8, help="runs per scenario (default 8)")
    p.add_argument("--duration", type=float, default=500.0, help="seconds per run (default 500)")
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="worker counts (default 1 2)")
    p.add_argument("--repeat", type=int, default=1, help="measurements per worker count, alternating; the "
                   "fastest is kept (default 1)")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    full = campaign_from_toml(args.campaign)
    campaign = full.replace(runs=args.runs, scenarios=tuple(s.replace(duration=args.duration) for s in full.scenarios))
    trials = [[measure(campaign, n) for n in args.workers] for _ in range(args.repeat)]
    results = [max(by_count, key=lambda r: r["runs_per_min"]) for by_count in zip(*trials)]
    base = results[0]
    for r in results:
        r["parallel_efficiency"] = (r["runs_per_min"] / base["runs_per_min"]) * base["workers"] / r["workers"]
    best = results[-1]
    # Estimate, not measurement: run cost linear in duration, the measured speed-up kept.
    serial_s = full.runs * sum(base["mean_run_wall_s"][s.name] * s.duration / args.duration for s in full.scenarios)
    out = {"machine": platform.processor() or platform.machine(), "campaign": args.campaign,
           "measured": {"runs_per_scenario": args.runs, "duration_s": args.duration,
                        "scenarios": [s.name for s in campaign.scenarios], "results": results},
           "extrapolation": {"runs_per_scenario": full.runs, "durations_s": [s.duration for s in full.scenarios],
                             "workers": best["workers"],
                             "wall_h": serial_s * base["runs_per_min"] / best["runs_per_min"] / 3600}}
    if args.json:
        print(json.dumps(out, indent=2))
        return
    m = out["measured"]
    print(f"measured: {len(m['scenarios'])} scenarios x {args.runs} runs x {args.duration:g} s "
          f"({', '.join(m['scenarios'])}) on {out['machine']}")
    print(f"{'workers':>8}{'runs/min':>10}{'efficiency':>12}{'utilisation':>13}{'campaign s':>12}{'start s':>9}"
          f"{'failed':>8}{'load':>12}  peak RSS/worker [MiB]")
    for r in results:
        rss = ", ".join(f"{x:.0f}" for x in r["peak_rss_per_worker_MiB"])
        load = "-".join(f"{x:.1f}" for x in r["load_average"])
        print(f"{r['workers']:>8}{r['runs_per_min']:>10.2f}{r['parallel_efficiency']:>12.2f}"
              f"{r['worker_utilisation']:>13.2f}"
              f"{r['campaign_wall_s']:>12.1f}{r['cluster_start_s']:>9.1f}{r['failed']:>8}{load:>12}  {rss}")
    print("mean run wall [s]: " + ", ".join(f"{k} {v:.2f}" for k, v in base["mean_run_wall_s"].items()))
    e = out["extrapolation"]
    print(f"EXTRAPOLATED (not measured): {e['runs_per_scenario']} runs x {len(e['durations_s'])} scenarios x "
          f"{np.unique(e['durations_s']).tolist()} s on {e['workers']} workers: about {e['wall_h']:.2f} h")


if __name__ == "__main__":
    main()
