"""RH-NME planner cost: the fast planner against the naive reference, on states of a paper-case3 run.

The states (t, theta_hat, P, nu, D) are the planner's arguments at every step of a short
paper-case3 run. On them this reports

* ``rh_step_ms``: median plan time per step at Nc = 10 of :class:`testbed.planning.receding_horizon.RecedingHorizon`
  (default solver), the states replayed in order as in the run (so warm starts are the run's);
  each state is timed in ``passes`` replays and its best time kept, which takes out the
  interference of other processes (the plain median over all timings is ``rh_step_ms_all``);
* ``rh_naive_step_ms``: median time of :func:`testbed.planning.reference.solve_naive` (the paper's
  formulation: scipy's BFGS with finite differences over the 4 Nc excitation values, the Joseph
  recursion step by step) on ``naive_states`` of the states, evenly spaced; ``rh_speedup``;
* ``rh_cost_rel_diff``: the largest ``|J_fast - J_naive| / J_naive`` there, both costs by the same
  exact function :func:`testbed.planning.reference.joseph_cost` (``rh_fast_worse_rel`` keeps the sign:
  how much worse the fast planner's cost is, at most);
* ``scaling_nc``: ``rh_step_ms`` for each horizon in ``horizons``;
* with ``--breakdown``: where one plan's time goes (:func:`testbed.benchmark.plan_breakdown`)
  and the Hessian evaluations per plan for each horizon.

    python benchmarks/bench_planner.py [--duration 200] [--naive-states 20] [--passes 5] [--breakdown] [--json]
"""

from __future__ import annotations

import argparse
import json

from testbed.benchmark import plan_breakdown, planner_benchmark, run_states


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=200.0, help="paper-case3 run whose states are used [s]")
    p.add_argument("--naive-states", type=int, default=20)
    p.add_argument("--passes", type=int, default=5)
    p.add_argument("--plant", choices=("mujoco", "analytic"), default="mujoco")
    p.add_argument("--breakdown", action="store_true", help="also time the parts of one plan")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    out = planner_benchmark(args.duration, args.naive_states, args.passes, plant=args.plant)
    if args.breakdown:
        out["breakdown"] = plan_breakdown(run_states(args.duration, args.plant))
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
    if args.breakdown:
        b = out["breakdown"]
        rows += [(f"{key[:-3]} us", f"{b[key]:.1f}", "median, one warm state") for key in
                 ("plan_us", "kernel_step_us")]
        rows += [(f"hessian_evals[{N}]", f"{h['median']:.0f} / {h['mean']:.2f}", "median / mean per plan")
                 for N, h in b["hessian_evaluations"].items()]
    for name, value, note in rows:
        print(f"{name:<20}{value:>14}  {note}")


if __name__ == "__main__":
    main()
