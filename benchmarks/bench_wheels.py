"""Cost of one receding-horizon plan against the number of wheels.

The four-wheel paper case has a 1-D null space and the compiled Newton path; the six-wheel
pyramid (examples/models) has a 3-D null space, per-wheel spin inertias and the generic
L-BFGS-B path. Each planner replays the states of its own run (RecordingPlanner) from a reset,
``--passes`` times; the table gives the median of each state's fastest pass. The four-wheel
states are also replayed with ``solver="lbfgs"``, to separate the solver from the wheel count.

    python benchmarks/bench_wheels.py [--duration 300] [--passes 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from testbed.benchmark import time_plans
from testbed.config import get_scenario
from testbed.config.files import scenario_from_toml
from testbed.planning.protocol import RecordingPlanner
from testbed.run import run
from testbed.run.parts import make_planner, noise_covariance

PYRAMID = Path(__file__).resolve().parents[1] / "examples" / "models" / "pyramid_case3.toml"


def states_of(scn) -> list:
    recorder = RecordingPlanner(make_planner(scn, noise_covariance(scn)))
    run(scn, planner=recorder)
    return recorder.states


def measure(duration: float, passes: int) -> dict:
    out = {"duration_s": duration, "passes": passes, "load_average": [os.getloadavg()[0]]}
    for label, scn, solver in (("paper-case3, 4 wheels, newton", get_scenario("paper-case3"), "newton"),
                               ("paper-case3, 4 wheels, lbfgs", get_scenario("paper-case3"), "lbfgs"),
                               ("pyramid-case3, 6 wheels, lbfgs", scenario_from_toml(PYRAMID), "lbfgs")):
        scn = scn.replace(duration=duration)
        states = states_of(scn)
        planner = make_planner(scn, noise_covariance(scn))
        planner.solver = solver  # the same planner on the path to time
        best = time_plans(planner, states, passes)[0].min(axis=0)
        out[label] = {"plans": len(states), "median_ms": 1e3 * float(np.median(best)),
                      "p90_ms": 1e3 * float(np.quantile(best, 0.9))}
    out["load_average"].append(os.getloadavg()[0])
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=300.0)
    parser.add_argument("--passes", type=int, default=3)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    out = measure(args.duration, args.passes)
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"RH-NME plan cost, {args.duration:g} s of states, best of {args.passes} passes "
          f"(load average {out['load_average'][0]:.2f} -> {out['load_average'][1]:.2f})")
    print("| planner | plans | median [ms] | 90th percentile [ms] |\n|---|---|---|---|")
    for label, row in out.items():
        if isinstance(row, dict):
            print(f"| {label} | {row['plans']} | {row['median_ms']:.2f} | {row['p90_ms']:.2f} |")


if __name__ == "__main__":
    main()
