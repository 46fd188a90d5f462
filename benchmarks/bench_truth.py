"""Truth-plant cost: 5000 s of MuJoCo with the wheel drive in the loop vs raw mj_step.

Prints a table, or one JSON object with ``--json``. Both measurements are taken in the same
process, in alternation, ``--repeat`` times; medians and their ratio are reported.

    python benchmarks/bench_truth.py [--duration 5000] [--repeat 3] [--json] [--basilisk]

``--basilisk`` also times the Basilisk truth against the MuJoCo truth, both from rest on the
realizable preset (Basilisk refuses the paper's inertia), in alternation; needs
``pip install -e ".[basilisk]"``. From the tumble the drive is timed twice: with the torque at
every RK4 stage (the plant's) and held within each physics step (its dry-friction path).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

import mujoco

from testbed.benchmark import basilisk_truth_seconds, mujoco_truth_seconds
from testbed.physics.nominal import paper_nominal
from testbed.physics.mujoco_plant import MujocoPlant
from testbed.config.spacecraft import PAPER


def drive_loop(duration: float, start: dict, per_stage: bool = True) -> tuple[float, int]:
    """Wall time [s] of the drive from ``start``; ``per_stage=False`` holds the torque within each
    physics step (the drive used with dry friction) instead of evaluating it at every RK4 stage."""
    plant = MujocoPlant(PAPER)
    plant._per_stage = per_stage
    plant.reset(**start)
    t0 = time.perf_counter()
    for k in range(int(duration)):
        plant.step(paper_nominal(float(k)), 1.0)
    return time.perf_counter() - t0, int(round(duration / plant.dt))


def raw_steps(nsteps: int) -> float:
    plant = MujocoPlant(PAPER)
    m, d = plant.model, plant.data
    d.qvel[6:] = [0.0, 20.0, 100.0, 0.0]
    t0 = time.perf_counter()
    mujoco.mj_step(m, d, nstep=nsteps)
    return time.perf_counter() - t0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=5000.0)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--json", action="store_true")
    p.add_argument("--basilisk", action="store_true")
    args = p.parse_args()
    tumble = {"omega_BN_B": [0.01, -0.02, 0.015], "nu": [20.0, -30.0, 40.0, 10.0]}
    starts = {"rest": ({}, True), "tumble": (tumble, True), "tumble, torque held per step": (tumble, False)}
    out = {"duration_s": args.duration, "repeat": args.repeat, "machine": platform.processor() or platform.machine(),
           "mujoco": mujoco.__version__}
    for name, (start, per_stage) in starts.items():
        loop, raw = [], []
        for _ in range(args.repeat):
            w, nsteps = drive_loop(args.duration, start, per_stage)
            loop.append(w)
            raw.append(raw_steps(nsteps))
        out[name] = {"physics_steps": nsteps, "drive_loop_s": statistics.median(loop),
                     "raw_mj_step_s": statistics.median(raw),
                     "ratio": statistics.median(loop) / statistics.median(raw)}
    if args.basilisk:
        engines = {"basilisk": [], "mujoco": []}
        for _ in range(args.repeat):
            engines["basilisk"].append(basilisk_truth_seconds(args.duration))
            engines["mujoco"].append(mujoco_truth_seconds(args.duration))
        out["engines_realizable_rest_s"] = {k: statistics.median(v) for k, v in engines.items()}
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"{args.duration:g} s of truth simulation, medians of {args.repeat} (MuJoCo {out['mujoco']})")
    print(f"{'start':<30}{'steps':>10}{'drive loop [s]':>16}{'raw mj_step [s]':>17}{'ratio':>8}")
    for name in starts:
        r = out[name]
        print(f"{name:<30}{r['physics_steps']:>10}{r['drive_loop_s']:>16.3f}{r['raw_mj_step_s']:>17.3f}{r['ratio']:>8.2f}")
    if args.basilisk:
        e = out["engines_realizable_rest_s"]
        print(f"realizable preset from rest, drive loop [s]: Basilisk {e['basilisk']:.3f}, MuJoCo {e['mujoco']:.3f}")


if __name__ == "__main__":
    main()
