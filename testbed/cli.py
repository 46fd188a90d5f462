"""Command line: ``testbed SUBCOMMAND ...`` (also ``python -m testbed``).

Errors print one line on stderr and exit 2 (bad usage or input) or 1 (failure at run
time); ``--debug`` shows the traceback instead.

Longer than the other modules (about 390 lines) for a reason: one short function per
subcommand and the parser that names them, kept together so that every exit code and error
path of the command line is in one place.
"""

from __future__ import annotations

import argparse
import ipaddress
import json
import os
import signal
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
    from testbed.run.crosscheck import TARGETS, run_crosscheck

    out = None
    if args.out is not None:
        from testbed.outputs import check_output_path

        out = check_output_path(args.out)
    if args.model is None:
        summaries, traces = run_crosscheck(args.duration)
    else:
        from testbed.config.mjcf_reader import read_mjcf

        summaries, traces = run_crosscheck(args.duration, read_mjcf(args.model))
    if out is not None:
        from testbed.recording import shell_command, write_crosscheck_recording

        model = [] if args.model is None else ["--model", args.model]
        command = shell_command(["crosscheck", "--duration", repr(args.duration), *model, "--out", str(out)])
        print(f"wrote {write_crosscheck_recording(summaries, traces, out, command)}", file=sys.stderr)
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
    from testbed.physics.mjcf import export_model
    from testbed.config.spacecraft import PRESETS

    if args.preset not in PRESETS:
        raise UsageError(f"unknown spacecraft preset {args.preset!r}; choose from {sorted(PRESETS)}")
    export_model(PRESETS[args.preset], args.path)
    print(f"wrote {args.path}")
    return 0


def _cmd_list(args: argparse.Namespace) -> int:
    from testbed.config import SCENARIOS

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


def _resolve_scenario(ref: str, model: str | None = None):
    """A registered scenario by name, or a scenario file (``*.toml``); ``model``, an MJCF file
    (``--model``), replaces its spacecraft as the truth."""
    from testbed.config.files import scenario_from_toml
    from testbed.config import get_scenario

    scn = scenario_from_toml(ref) if ref.endswith(".toml") else get_scenario(ref)
    if model is None:
        return scn
    from testbed.config.mjcf_reader import read_mjcf

    spacecraft = read_mjcf(model)
    try:
        return scn.replace(spacecraft=spacecraft)
    except ValueError as e:
        raise UsageError(f"--model {model}: {e} (give the scenario's estimator.theta0 for these wheels "
                         "in a scenario file)") from None


def _cmd_validate(args: argparse.Namespace) -> int:
    scn = _resolve_scenario(args.scenario)
    print(f"{args.scenario}: valid scenario {scn.name!r} ({scn.estimator.kind} + {scn.planner.kind}, "
          f"{scn.duration:g} s, seed {scn.seed})")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from testbed.outputs import check_output_path
    from testbed.recording import shell_command, write_run_recording
    from testbed.run import run
    from testbed.run.results import summary_lines

    scn = _resolve_scenario(args.scenario, args.model)
    changes = {k: v for k, v in (("seed", args.seed), ("duration", args.duration), ("plant", args.plant))
               if v is not None}
    scn = scn.replace(**changes)
    out = check_output_path(args.out or f"runs/{scn.name}-seed{scn.seed}.rrd")
    result = run(scn, progress=_Progress(scn.name))
    # A stopped run is recorded too: what it completed is worth inspecting.
    model = [] if args.model is None else ["--model", args.model]
    command = shell_command(["run", args.scenario, "--seed", str(scn.seed), "--duration", repr(scn.duration),
                             "--plant", scn.plant, *model, "--out", str(out)])
    print(f"wrote {write_run_recording(result, scn, out, command)}", file=sys.stderr)
    s = result.summary.to_dict()
    # The summary beside the recording: complete, or marked with why the run stopped early.
    out.with_suffix(".json").write_text(json.dumps(s, indent=2) + "\n")
    if args.figures:
        from testbed.analysis.figures import write_figures

        paths = write_figures(result.summary, result.series, args.figures, scn.paper_figures)
        print(f"wrote {len(paths)} figures to {args.figures}", file=sys.stderr)
    code = 0 if s["status"] == "completed" else 130 if s["status"] == "interrupted" else 1
    if args.json:
        print(json.dumps(s))
        return code
    print(f"{s['scenario']} on {s['plant']}: {s['duration_s']:g} s, seed {s['seed']}, "
          f"estimator {s['estimator']}, planner {s['planner']}")
    if code:
        print(f"  status {s['status']} after {s['completed_s']:g} s")
    print("\n".join(summary_lines(s)))
    print(f"  wall time [s]                 {s['wall_s']:.1f}")
    return code


def _cmd_view(args: argparse.Namespace) -> int:
    from testbed.recording.viewer import (NoDisplayError, check_ports_free, display_missing, run_viewer,
                                          viewer_command)

    argv, url = viewer_command(args.paths, web=args.web, web_port=args.port, grpc_port=args.grpc_port,
                               bind=args.bind)
    if not args.web and display_missing():
        raise NoDisplayError("no display for the desktop viewer ($DISPLAY and $WAYLAND_DISPLAY are unset): "
                             "add --web to serve it to a browser")
    if args.web:
        check_ports_free(args.bind, {"--port": args.port, "--grpc-port": args.grpc_port})
        print(f"serving the web viewer at {url} (Ctrl-C stops it)", flush=True)
    return run_viewer(argv)


def _cmd_info(args: argparse.Namespace) -> int:
    from testbed.recording import describe, read_recording

    print(describe(read_recording(args.path)))
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from testbed.outputs import check_output_path
    from testbed.recording import shell_command, write_compare_recording

    out = check_output_path(args.out)
    command = shell_command(["compare", *args.paths, "--out", str(out)])
    print(f"wrote {write_compare_recording(args.paths, out, command)}")
    return 0


def _campaign_progress(done: int, total: int, row: dict) -> None:
    """One line per finished run on stderr: a progress display that is also a log."""
    detail = f"{row['wall_s']:.1f} s" if row["status"] == "completed" else row["error"]
    print(f"[{done:>{len(str(total))}}/{total}] {row['scenario']} run {row['run']}: {row['status']} ({detail})",
          file=sys.stderr, flush=True)


def _cmd_campaign(args: argparse.Namespace) -> int:
    from testbed.campaign.cluster import dask_client
    from testbed.campaign.execute import run_campaign
    from testbed.campaign.spec import campaign_from_toml

    campaign = campaign_from_toml(args.path)
    out = args.out or f"runs/campaigns/{campaign.name}"
    with dask_client(args.scheduler, args.workers) as client:
        if client.dashboard_link:
            print(f"dask dashboard: {client.dashboard_link}", file=sys.stderr)
        result = run_campaign(campaign, out, client, progress=_campaign_progress)
    print(f"{campaign.name}: {result.completed} completed, {result.failed} failed, {result.skipped} completed "
          f"before; results in {out} (summarise with `testbed report {out}`)")
    # Failed runs are results; a campaign with nothing completed is a failure.
    return 0 if result.completed + result.skipped else 1


def _cmd_report(args: argparse.Namespace) -> int:
    from testbed.campaign.report import write_report

    table, paths = write_report(args.campaign_dir, args.out)
    print(table)
    for path in paths:
        print(f"wrote {path}", file=sys.stderr)
    return 0


def _cmd_identifiability(args: argparse.Namespace) -> int:
    from testbed.analysis.identifiability_report import analyse_recording, analyse_run, format_analysis, format_comparison

    analyses = []
    for source in args.sources:
        if source.endswith(".rrd"):
            from testbed.recording import read_recording

            analyses.append(analyse_recording(read_recording(source)))
            continue
        from testbed.run import run

        scn = _resolve_scenario(source, args.model)
        scn = scn.replace(**{k: v for k, v in (("seed", args.seed), ("duration", args.duration), ("plant", args.plant))
                             if v is not None})
        analyses.append(analyse_run(run(scn, progress=_Progress(scn.name)), scn))
    if args.json:
        print(json.dumps(analyses))
        return 0
    print("\n\n".join(format_analysis(a) for a in analyses))
    if len(analyses) > 1:
        print("\n" + format_comparison(analyses))
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from testbed.benchmark import benchmark, format_table

    if args.quick:  # a smoke run of every measurement, minutes shorter; not for quoting
        out = benchmark(duration=200.0, crosscheck_duration=50.0, scaling_durations=(50.0, 100.0, 200.0),
                        planner_duration=30.0)
    else:
        out = benchmark(repeat=args.repeat)
    print(json.dumps(out, indent=2) if args.json else format_table(out))
    return 0


def _port(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a port number 1..65535, got {text!r}") from None
    if not 1 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"must be a port number 1..65535, got {text!r}")
    return v


def _address(text: str) -> str:
    try:
        return str(ipaddress.ip_address(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an IPv4 or IPv6 address (127.0.0.1, 0.0.0.0, ::), got {text!r}") from None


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


MODEL_HELP = "an MJCF spacecraft as the truth (conventions: docs/truth-model.md)"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="testbed", description=__doc__.splitlines()[0])
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = p.add_subparsers(dest="command", required=True)

    c = sub.add_parser("crosscheck", help="MuJoCo truth vs the analytic twin, from rest and from a tumble")
    c.add_argument("--duration", type=_positive_seconds, default=5000.0, help="seconds to simulate (default 5000)")
    c.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    c.add_argument("--model", metavar="PATH.xml", help=MODEL_HELP + " (default: the paper's spacecraft)")
    c.add_argument("--out", metavar="PATH.rrd", help="also write a Rerun recording of both plants' traces "
                   "(default: none; the cross-check is an acceptance test first)")
    c.set_defaults(func=_cmd_crosscheck)

    sub.add_parser("list", help="show the registered scenarios").set_defaults(func=_cmd_list)

    r = sub.add_parser("run", help="run an identification scenario")
    r.add_argument("scenario", help="a registered scenario (see `testbed list`) or a scenario file FILE.toml")
    r.add_argument("--duration", type=_positive_seconds, default=None, help="seconds (default: the scenario's, 5000)")
    r.add_argument("--seed", type=_seed, default=None, help="noise seed (default: the scenario's, 0)")
    r.add_argument("--plant", choices=["mujoco", "analytic"], help="truth plant (default: the scenario's, mujoco)")
    r.add_argument("--model", metavar="PATH.xml", help=MODEL_HELP + " (default: the scenario's spacecraft)")
    r.add_argument("--figures", metavar="DIR", help="write PNG figures into DIR")
    r.add_argument("--json", action="store_true", help="print one JSON summary object on stdout")
    r.add_argument("--out", metavar="PATH.rrd", help="Rerun recording (default runs/<scenario>-seed<N>.rrd)")
    r.set_defaults(func=_cmd_run)

    v = sub.add_parser("view", help="open recordings in the Rerun viewer")
    v.add_argument("paths", nargs="+", metavar="PATH.rrd", help="recordings (several run recordings share a layout)")
    v.add_argument("--web", action="store_true", help="serve the web viewer and print its URL")
    v.add_argument("--port", type=_port, default=9090, help="web viewer HTTP port with --web (default 9090)")
    v.add_argument("--grpc-port", type=_port, default=9876, help="data port with --web (default 9876)")
    v.add_argument("--bind", metavar="ADDRESS", type=_address, default="127.0.0.1",
                   help="address the viewer listens on (default 127.0.0.1; 0.0.0.0 for every interface)")
    v.set_defaults(func=_cmd_view)

    i = sub.add_parser("info", help="summarise a recording without a viewer")
    i.add_argument("path", metavar="PATH.rrd")
    i.set_defaults(func=_cmd_info)

    m = sub.add_parser("compare", help="overlay run recordings in one recording")
    m.add_argument("paths", nargs="+", metavar="RUN.rrd", help="recordings written by `testbed run`")
    m.add_argument("--out", metavar="PATH.rrd", default="runs/compare.rrd", help="default runs/compare.rrd")
    m.set_defaults(func=_cmd_compare)

    v = sub.add_parser("validate", help="check a scenario file (or name) without running it")
    v.add_argument("scenario", help="FILE.toml or a registered scenario name")
    v.set_defaults(func=_cmd_validate)

    g = sub.add_parser("campaign", help="Monte Carlo campaign of dispersed runs on Dask (resumes when re-run)")
    g.add_argument("path", metavar="FILE.toml", help="campaign file (format: docs/campaigns.md)")
    g.add_argument("--scheduler", metavar="ADDRESS", help="submit to an existing Dask scheduler, e.g. tcp://host:8786 "
                   "(default: a local cluster on 127.0.0.1)")
    g.add_argument("--workers", type=int, default=None, help="local worker processes (default: one per core)")
    g.add_argument("--out", metavar="DIR", help="campaign directory (default runs/campaigns/<name>)")
    g.set_defaults(func=_cmd_campaign)

    t = sub.add_parser("report", help="percentile table and fan chart of a campaign's results")
    t.add_argument("campaign_dir", metavar="CAMPAIGN_DIR", help="directory written by `testbed campaign`")
    t.add_argument("--out", metavar="DIR", help="where report.md and param_error_fan.png go (default CAMPAIGN_DIR)")
    t.set_defaults(func=_cmd_report)

    d = sub.add_parser("identifiability", help="what a run's wheel rates can teach about the axes: "
                       "information eigen-structure, wheel directions x bus axes")
    d.add_argument("sources", nargs="+", metavar="SCENARIO|FILE.toml|RUN.rrd",
                   help="scenarios to run (several: compared side by side) or run recordings to read")
    d.add_argument("--duration", type=_positive_seconds, default=None, help="seconds (default: the scenario's)")
    d.add_argument("--seed", type=_seed, default=None, help="noise seed (default: the scenario's)")
    d.add_argument("--plant", choices=["mujoco", "analytic"], help="truth plant (default: the scenario's, mujoco)")
    d.add_argument("--model", metavar="PATH.xml", help=MODEL_HELP + " for the scenarios run (default: theirs)")
    d.add_argument("--json", action="store_true", help="print a JSON list, one object per source")
    d.set_defaults(func=_cmd_identifiability)

    b = sub.add_parser("bench", help="performance benchmark: RH-NME planner, case-3 run vs the physics floor, scaling")
    b.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    b.add_argument("--repeat", type=int, default=1, help="end-to-end case-3 runs (median), default 1")
    b.add_argument("--quick", action="store_true", help="short durations: checks the benchmark runs, numbers not quotable")
    b.set_defaults(func=_cmd_bench)

    e = sub.add_parser("export-model", help="write a spacecraft preset as MJCF")
    e.add_argument("preset", help="spacecraft preset name (paper, realizable)")
    e.add_argument("path", help="output .xml path")
    e.set_defaults(func=_cmd_export_model)
    return p


def _interrupt(signum, frame):
    raise KeyboardInterrupt  # SIGTERM stops a run the way Ctrl-C does: cleanly, keeping its results


def single_threaded_blas() -> None:
    """One BLAS thread, unless the user set OPENBLAS_NUM_THREADS: a run is many tiny (<= 12 x 12)
    linear-algebra calls, where BLAS threads only add overhead (about 6x slower on 2 cores)."""
    if "OPENBLAS_NUM_THREADS" not in os.environ:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1, user_api="blas")


def main(argv: list[str] | None = None) -> int:
    single_threaded_blas()
    parser = build_parser()
    args = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, _interrupt)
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
