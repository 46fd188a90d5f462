"""Where a run's control step goes: the time per step of each part the loop calls.

    python benchmarks/bench_loop_parts.py [--duration 2000] [SCENARIO ...]

Each scenario (default inorbit-case3-best and case3-best) runs once without recording, with a
timer around each call the loop makes into its parts: the truth's step, the sensors, the
estimator's update and covariance check, the planner, the momentum model and, in orbit, the
in-orbit record. Prints the run's wall time per control step and each part's [µs]; what is
left is the loop's own Python (the series, the checks). The timers cost about a microsecond a
call, so the total is a little above an untimed run's.
"""

import argparse
import functools
import time

from testbed.config import get_scenario
from testbed.run import run
from testbed.run.inorbit import InOrbit
from testbed.run.parts import build_parts

#: (label, part, method) of each call timed.
CALLS = (("plant.step", "plant", "step"), ("sensors.measure", "sensors", "measure"),
         ("estimator.update", "estimator", "update"), ("estimator.repair_covariance", "estimator", "repair_covariance"),
         ("planner.plan", "planner", "plan"), ("momentum.at", "momentum", "at"))


def timed(f, label: str, spent: dict):
    """``f`` adding the seconds of each call to ``spent[label]``."""
    @functools.wraps(f)
    def call(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return f(*args, **kwargs)
        finally:
            spent[label] = spent.get(label, 0.0) + time.perf_counter() - t0
    return call


def parts_per_step(name: str, duration: float) -> tuple[float, dict]:
    """Wall time per control step [µs] of scenario ``name`` and ``{label: µs per step}``."""
    scn = get_scenario(name).replace(duration=duration)
    parts, spent = build_parts(scn), {}
    for label, part, method in CALLS:
        obj = getattr(parts, part)
        setattr(obj, method, timed(getattr(obj, method), label, spent))
    record = InOrbit.record
    InOrbit.record = timed(record, "in-orbit record", spent)
    try:
        result = run(scn, parts)
    finally:
        InOrbit.record = record
    per_step = 1e6 / scn.control_steps
    return result.summary.wall_s * per_step, {k: v * per_step for k, v in spent.items()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenarios", nargs="*", default=["inorbit-case3-best", "case3-best"])
    p.add_argument("--duration", type=float, default=2000.0)
    args = p.parse_args()
    for name in args.scenarios:
        total, spent = parts_per_step(name, args.duration)
        rest = total - sum(spent.values())
        print(f"{name} ({args.duration:g} s): {total:.0f} us per control step; "
              + ", ".join(f"{k} {v:.0f}" for k, v in spent.items()) + f", the rest {rest:.0f}", flush=True)


if __name__ == "__main__":
    main()
