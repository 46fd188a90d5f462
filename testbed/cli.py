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
