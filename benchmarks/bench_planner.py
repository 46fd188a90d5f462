"""RH-NME planner cost: the fast planner against the naive reference, on states of a paper-case3 run.

The states (t, theta_hat, P, nu, D) are the planner's arguments at every step of a short
paper-case3 run. On them this reports

* ``rh_step_ms``: median plan time per step at Nc = 10 of :class:`testbed.planners.RecedingHorizon`
  (default solver), the states replayed in order as in the run (so warm starts are the run's);
  each state is timed in ``passes`` replays and its best time kept, which takes out the
  interference of other processes (the plain median over all timings is ``rh_step_ms_all``);
* ``rh_naive_step_ms``: median time of :func:`testbed.planners.solve_naive` (the paper's
  formulation: scipy's BFGS with finite differences over the 4 Nc excitation values, the Joseph
  recursion step by step) on ``naive_states`` of the states, evenly spaced; ``rh_speedup``;
* ``rh_cost_rel_diff``: the largest ``|J_fast - J_naive| / J_naive`` there, both costs by the same
  exact function :func:`testbed.planners.joseph_cost` (``rh_fast_worse_rel`` keeps the sign:
  how much worse the fast planner's cost is, at most);
* ``scaling_nc``: ``rh_step_ms`` for each horizon in ``horizons``.

    python benchmarks/bench_planner.py [--duration 200] [--naive-states 20] [--passes 5] [--json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import time
from contextlib import contextmanager

import numpy as np

from testbed.geometry import axes_from_theta, nullspace_projector
from testbed.planners import RecedingHorizon, joseph_cost, solve_naive
from testbed.runner import make_planner, noise_covariance, run
from testbed.scenarios import get_scenario

HORIZONS = (1, 5, 10, 20, 50)


@contextmanager
def _recording_plans(states: list):
    """Append the arguments of every ``RecedingHorizon.plan`` call to ``states`` meanwhile."""
    plan = RecedingHorizon.plan

    def recording(self, t, theta_hat, P, nu, D):
        states.append((t, np.array(theta_hat, dtype=float), np.array(P, dtype=float), np.array(nu, dtype=float),
                       np.array(D, dtype=float)))
        return plan(self, t, theta_hat, P, nu, D)

    RecedingHorizon.plan = recording
    try:
        yield
    finally:
        RecedingHorizon.plan = plan


def run_states(duration: float, plant: str = "mujoco") -> list:
    """The planner's arguments at each step of paper-case3 run for ``duration`` [s]."""
    states: list = []
    with _recording_plans(states):
        run(get_scenario("paper-case3").replace(duration=duration), plant_kind=plant)
    return states


def make_case3_planner(horizon: int = 10) -> RecedingHorizon:
    """The planner paper-case3 builds, with ``horizon`` steps."""
    scn = get_scenario("paper-case3")
    scn = scn.replace(planner=dataclasses.replace(scn.planner, horizon=horizon))
    return make_planner(scn, noise_covariance(scn))


def time_plans(planner: RecedingHorizon, states: list, passes: int) -> tuple[np.ndarray, list]:
    """Plan times [s] (passes, states), each pass replaying ``states`` in order from a reset
    planner, and the first pass's solutions ``n_seq``."""
    times = np.empty((passes, len(states)))
    solutions = []
    for i in range(passes):
        planner.reset()
        for k, state in enumerate(states):
            t0 = time.perf_counter()
            planner.plan(*state)
            times[i, k] = time.perf_counter() - t0
            if i == 0:
                solutions.append(planner.last_result_.n_seq)
    return times, solutions


def planner_benchmark(duration: float = 200.0, naive_states: int = 20, passes: int = 5,
                      horizons: tuple[int, ...] = HORIZONS, plant: str = "mujoco") -> dict:
    """All the measurements of the module docstring as one JSON-ready dict (times in ms)."""
    load_before = os.getloadavg()[0]
    states = run_states(duration, plant)
    planner = make_case3_planner(10)
    times, fast = time_plans(planner, states, passes)
    solvers = []
    for state in states:  # which path each call took (a replay from reset, as timed)
        planner.plan(*state)
        solvers.append(planner.last_result_.solver)
    planner.reset()

    picks = np.unique(np.linspace(0, len(states) - 1, min(naive_states, len(states))).round().astype(int))
    naive_times, rel_diff = [], []
    for k in picks:
        t, theta_hat, P, nu, D = states[k]
        t0 = time.perf_counter()
        n_naive, _ = solve_naive(planner, *states[k])
        naive_times.append(time.perf_counter() - t0)
        args = (P, nu, D, nullspace_projector(axes_from_theta(theta_hat)), planner.R, planner.I_w, planner.rho(t),
                planner.dT)
        J_fast, J_naive = joseph_cost(*args, fast[k]), joseph_cost(*args, n_naive)
        rel_diff.append((J_fast - J_naive) / J_naive)

    scaling = {}
    for N in horizons:
        best = time_plans(make_case3_planner(N), states, max(1, passes - 2))[0].min(axis=0)
        scaling[str(N)] = 1e3 * float(np.median(best))
    rh_step = 1e3 * float(np.median(times.min(axis=0)))
    rh_naive = 1e3 * statistics.median(naive_times)
    return {
        "states": len(states), "duration_s": duration, "plant": plant, "passes": passes,
        "rh_step_ms": rh_step,
        "rh_step_ms_all": 1e3 * float(np.median(times)),
        "rh_step_ms_p90": 1e3 * float(np.quantile(times.min(axis=0), 0.9)),
        "rh_newton_share": solvers.count("newton") / len(solvers),
        "rh_naive_step_ms": rh_naive, "naive_states": int(picks.size),
        "rh_speedup": rh_naive / rh_step,
        "rh_cost_rel_diff": float(np.max(np.abs(rel_diff))),
        "rh_fast_worse_rel": float(np.max(rel_diff)),
        "scaling_nc": scaling,
        "load_average": [load_before, os.getloadavg()[0]],
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=200.0, help="paper-case3 run whose states are used [s]")
    p.add_argument("--naive-states", type=int, default=20)
    p.add_argument("--passes", type=int, default=5)
    p.add_argument("--plant", choices=("mujoco", "analytic"), default="mujoco")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    out = planner_benchmark(args.duration, args.naive_states, args.passes, plant=args.plant)
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"RH-NME planner on {out['states']} states of a {out['duration_s']:g} s paper-case3 run "
          f"({out['plant']}), load average {out['load_average'][0]:.2f} -> {out['load_average'][1]:.2f}")
    rows = [
        ("rh_step_ms", f"{out['rh_step_ms']:.4f}", f"median, best of {out['passes']} passes per state"),
        ("rh_step_ms_all", f"{out['rh_step_ms_all']:.4f}", "median over all timings"),
        ("rh_step_ms_p90", f"{out['rh_step_ms_p90']:.4f}", "90th percentile"),
        ("rh_newton_share", f"{out['rh_newton_share']:.3f}", "calls on the Newton path"),
        ("rh_naive_step_ms", f"{out['rh_naive_step_ms']:.1f}", f"median over {out['naive_states']} states"),
        ("rh_speedup", f"{out['rh_speedup']:.0f}", "naive / fast"),
        ("rh_cost_rel_diff", f"{out['rh_cost_rel_diff']:.2e}", "max |J_fast - J_naive| / J_naive"),
        ("rh_fast_worse_rel", f"{out['rh_fast_worse_rel']:.2e}", "max (J_fast - J_naive) / J_naive"),
    ]
    rows += [(f"scaling_nc[{N}]", f"{ms:.4f}", "ms per step") for N, ms in out["scaling_nc"].items()]
    for name, value, note in rows:
        print(f"{name:<20}{value:>14}  {note}")


if __name__ == "__main__":
    main()
