"""The collapse of a disturbance-blind calibration under a constant inertial torque, and the fix.

    python benchmarks/bench_inorbit_collapse.py [--duration 5000] [--seed 0] [--torques 0,1e-6,1e-5,3e-5]

case3-best with a constant torque ``tau (1, 1, 1) / sqrt(3)`` in N on the bus (no orbit), run
twice per torque on the same seed: as it is (H_N held at H_N(0), blind to the torque) and with
the torque estimated (``[estimator] momentum = "propagated"``, residual-torque states in N,
``sigma_torque0 = 3e-5`` N m). Prints the worst unit-norm axis error [deg] and the final NEES
(12 parameters blind, 15 with the torque) of each: the table of docs/calibration.md, "In orbit".
"""

import argparse
import dataclasses

import numpy as np

from testbed.config import get_scenario
from testbed.config.environment import EnvironmentConfig
from testbed.run.loop import run


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=5000.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--torques", default="0,1e-6,1e-5,3e-5")
    args = p.parse_args()
    base = get_scenario("case3-best").replace(duration=args.duration, seed=args.seed)
    fixed = dataclasses.replace(base.estimator, momentum="propagated", sigma_torque0=3e-5, residual_frame="N")
    print(f"case3-best, seed {args.seed}, {args.duration:g} s; torque along (1, 1, 1)/sqrt(3) in N")
    print(f"{'torque [N m]':>13} {'blind: worst axis [deg]':>24} {'NEES (12)':>10} "
          f"{'estimated: worst axis [deg]':>28} {'NEES (15)':>10} {'torque err [N m]':>17}")
    for tau in (float(x) for x in args.torques.split(",")):
        env = None if tau == 0 else EnvironmentConfig(gravity_gradient=False,
                                                      residual_torque_N=tuple(tau * np.ones(3) / np.sqrt(3)))
        blind = run(base.replace(environment=env)).summary
        est = run(base.replace(environment=env or EnvironmentConfig(gravity_gradient=False), estimator=fixed)).summary
        print(f"{tau:>13g} {max(blind.axis_error_unit_deg):>24.3g} {blind.theta_nees:>10.3g} "
              f"{max(est.axis_error_unit_deg):>28.3g} {est.parameters_nees:>10.3g} {est.residual_torque_error_norm:>17.2g}",
              flush=True)


if __name__ == "__main__":
    main()
