"""Command line: ``testbed SUBCOMMAND ...`` (also ``python -m testbed``).

Errors print one line on stderr and exit 2 (bad usage or input) or 1 (failure at run
time); ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np


class UsageError(ValueError):
    """Bad command-line input: exit code 2."""


def _positive_seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds, got {text!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive finite number of seconds, got {text!r}")
    return v


def _cmd_crosscheck(args: argparse.Namespace) -> int:
    from testbed.crosscheck import TARGETS, run_crosscheck

    summaries, _ = run_crosscheck(args.duration)
    if args.json:
        print(json.dumps(summaries, indent=2))
    else:
        keys = ["max_omega_err", "max_omega", "max_nu_err", "max_attitude_err", "momentum_drift_rel",
                "max_drive_accel_err", "mujoco_wall_s", "analytic_wall_s", "passes"]
        print(f"MuJoCo truth vs analytic twin over {args.duration:g} s (targets: {TARGETS})")
        print(f"{'quantity':<22}" + "".join(f"{s:>14}" for s in summaries))
        for k in keys:
            print(f"{k:<22}" + "".join(f"{_fmt(summaries[s][k]):>14}" for s in summaries))
    return 0 if all(s["passes"] for s in summaries.values()) else 1


def _cmd_export_model(args: argparse.Namespace) -> int:
    from testbed.model import export_model
    from testbed.spacecraft import PRESETS

    if args.preset not in PRESETS:
        raise UsageError(f"unknown spacecraft preset {args.preset!r}; choose from {sorted(PRESETS)}")
    export_model(PRESETS[args.preset], args.path)
    print(f"wrote {args.path}")
    return 0


def _cmd_list(args: argparse.Namespace) -> int:
    from testbed.scenarios import SCENARIOS

    width = max(len(n) for n in SCENARIOS)
    for name, scn in SCENARIOS.items():
        print(f"{name:<{width}}  {scn.description}")
    return 0


class _Progress:
    """A one-line progress bar on stderr, drawn only when stderr is a terminal."""

    def __init__(self, label: str):
        self.label = label
        self.enabled = sys.stderr.isatty()
        self._last = -1

    def __call__(self, k: int, n: int) -> None:
        pct = 100 * k // n
        if not self.enabled or pct == self._last:
            return
        self._last = pct
        bar = "#" * (pct // 4)
        sys.stderr.write(f"\r{self.label} [{bar:<25}] {pct:3d}%  step {k}/{n}")
        if k == n:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _cmd_run(args: argparse.Namespace) -> int:
    from testbed.runner import run
    from testbed.scenarios import get_scenario

    scn = get_scenario(args.scenario)
    changes = {"seed": args.seed}
    if args.duration is not None:
        changes["duration"] = args.duration
    scn = scn.replace(**changes)
    result = run(scn, args.plant, progress=_Progress(scn.name))
    if args.figures:
        from testbed.figures import write_figures

        paths = write_figures(result.summary, result.series, args.figures, scn.paper_figures)
        print(f"wrote {len(paths)} figures to {args.figures}", file=sys.stderr)
    s = result.summary
    if args.json:
        print(json.dumps(s))
        return 0
    print(f"{s['scenario']} on {s['plant']}: {s['duration_s']:g} s, seed {s['seed']}, "
          f"estimator {s['estimator']}, planner {s['planner']}")
    print(f"  final |theta_hat - theta|     {s['param_error_norm']:.4g}")
    print("  final axis errors [deg]       " + ", ".join(f"{a:.3g}" for a in s["axis_error_deg"]))
    print(f"  final |h_hat - h| [N m s]     {s['momentum_error_norm']:.3g}")
    print(f"  max |n| [rad/s^2]             {s['max_excitation_norm']:.3g}")
    print(f"  max |omega| [rad/s]           {s['max_bus_rate']:.3g}")
    if s["trace_P"] is not None:
        print(f"  final trace P, max 1-sigma    {s['trace_P']:.3g}, {s['max_sigma']:.3g}")
    print(f"  wall time [s]                 {s['wall_s']:.1f}")
    return 0


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}")
    return v


def _fmt(v) -> str:
    return str(v) if isinstance(v, bool) else f"{v:.3e}"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="testbed", description=__doc__.splitlines()[0])
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = p.add_subparsers(dest="command", required=True)

    c = sub.add_parser("crosscheck", help="MuJoCo truth vs the analytic twin, from rest and from a tumble")
    c.add_argument("--duration", type=_positive_seconds, default=5000.0, help="seconds to simulate (default 5000)")
    c.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    c.set_defaults(func=_cmd_crosscheck)

    sub.add_parser("list", help="show the registered scenarios").set_defaults(func=_cmd_list)

    r = sub.add_parser("run", help="run an identification scenario")
    r.add_argument("scenario", help="a registered scenario (see `testbed list`)")
    r.add_argument("--duration", type=_positive_seconds, default=None, help="seconds (default: the scenario's, 5000)")
    r.add_argument("--seed", type=_seed, default=0, help="noise seed (default 0)")
    r.add_argument("--plant", choices=["mujoco", "analytic"], default="mujoco", help="truth plant (default mujoco)")
    r.add_argument("--figures", metavar="DIR", help="write PNG figures into DIR")
    r.add_argument("--json", action="store_true", help="print one JSON summary object on stdout")
    r.set_defaults(func=_cmd_run)

    e = sub.add_parser("export-model", help="write a spacecraft preset as MJCF")
    e.add_argument("preset", help="spacecraft preset name (paper, realizable)")
    e.add_argument("path", help="output .xml path")
    e.set_defaults(func=_cmd_export_model)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (UsageError, ValueError, FileNotFoundError) as e:
        if args.debug:
            raise
        print(f"testbed: error: {e}", file=sys.stderr)
        return 2
    except (RuntimeError, OSError) as e:
        if args.debug:
            raise
        print(f"testbed: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("testbed: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
