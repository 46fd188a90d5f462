"""The cross-check tumble's round-off floor: each engine against itself started one ulp away.

    python benchmarks/bench_tumble_roundoff.py [--environment FILE.toml|SCENARIO] [--duration 5000]
                                               [--engines mujoco,analytic,basilisk] [--dt 0.01]

Every engine is driven twice from the cross-check's tumble (``testbed crosscheck``'s commands,
the ``realizable`` bus): once as it starts, once with one component of ω(0) moved to the next
float (one ulp, about 1.7e-18 rad/s). The largest ‖Δω‖ between the two is what the tumble makes
of one rounding error: where two engines part by about that much, their difference is round-off
amplified by the motion, not a difference of their physics. Without ``--environment`` the
vacuum; Basilisk is left out where it is not installed.
"""

import argparse

import numpy as np

from testbed.api.crosscheck import crosscheck_environment
from testbed.config import REALIZABLE
from testbed.run.crosscheck import STARTS, drive
from testbed.run.parts import build_plant


def one_ulp_apart(engine: str, axis: int, duration: float, dt: float, environment) -> tuple[float, float]:
    """The largest ‖Δω‖ [rad/s] between ``engine`` from the tumble and from the tumble with
    ω(0)[axis] one ulp larger, and the time [s] of it."""
    start = STARTS["tumble"]
    moved = dict(start, omega_BN_B=[np.nextafter(w, np.inf) if i == axis else w
                                    for i, w in enumerate(start["omega_BN_B"])])
    a, b = (drive(build_plant(engine, REALIZABLE, dt, environment), s, duration) for s in (start, moved))
    d = np.linalg.norm(a.omega_BN_B - b.omega_BN_B, axis=1)
    return float(d.max()), float(a.t[d.argmax()])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--environment", default=None, help="a scenario (name or FILE.toml) with [orbit]/[environment]")
    p.add_argument("--duration", type=float, default=5000.0)
    p.add_argument("--dt", type=float, default=0.01)
    p.add_argument("--engines", default="mujoco,analytic,basilisk")
    args = p.parse_args()
    environment = None if args.environment is None else crosscheck_environment(args.environment, REALIZABLE)
    print(f"tumble, realizable, {args.duration:g} s at {args.dt:g} s, "
          f"{'the vacuum' if environment is None else args.environment}: max |omega - omega(ulp)| [rad/s]")
    for engine in args.engines.split(","):
        try:
            rows = [one_ulp_apart(engine, axis, args.duration, args.dt, environment) for axis in range(3)]
        except ValueError as e:  # Basilisk not installed
            print(f"{engine:>9}: skipped ({e})")
            continue
        print(f"{engine:>9}: " + ", ".join(f"omega0[{i}] {d:.2e} at {t:g} s" for i, (d, t) in enumerate(rows)),
              flush=True)


if __name__ == "__main__":
    main()
