"""Command line: ``testbed SUBCOMMAND ...`` (also ``python -m testbed``).

Errors print one line on stderr and exit 2 (bad usage or input, refused before any
simulation) or 1 (failure at run time); ``--debug`` shows the traceback instead. SIGINT and
SIGTERM exit 130 and never leave a broken output file (:mod:`testbed.outputs`).

Longer than the other modules (about 470 lines) for a reason: one short function per
subcommand and the parser that names them, kept together so that every exit code and error
path of the command line is in one place. Only the standard library and
:mod:`testbed.outputs` are imported before the command runs, so that a signal during the
imports is handled like any other.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import warnings

from testbed.outputs import (AtomicFiles, install_interrupt_handlers, interrupts_held, pause_point,
                             raise_if_interrupted, restore_handlers, strict_json)


class UsageError(ValueError):
    """Bad command-line input: exit code 2."""


def _positive_seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds, got {text!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive finite number of seconds, got {text!r}")
    return v


def _cmd_crosscheck(args: argparse.Namespace) -> int:
    from testbed.outputs import check_output_path
    from testbed.run.crosscheck import TARGETS, run_crosscheck

    out = None if args.out is None else check_output_path(args.out)
    with interrupts_held():  # the cross-check polls in its progress; the write completes
        summaries, traces = run_crosscheck(args.duration, progress=_Progress("crosscheck"))
        if out is not None:
            from testbed.recording import shell_command, write_crosscheck_recording

            command = shell_command(["crosscheck", "--duration", repr(args.duration), "--out", str(out)])
            print(f"wrote {write_crosscheck_recording(summaries, traces, out, command)}", file=sys.stderr)
        if args.json:
            print(strict_json(summaries, indent=2))
        else:
            keys = ["max_omega_err", "max_omega", "max_nu_err", "max_attitude_err", "momentum_drift_rel",
                    "max_drive_accel_err", "mujoco_wall_s", "analytic_wall_s", "status", "passes"]
            print(f"MuJoCo truth vs analytic twin over {args.duration:g} s (targets: {TARGETS})")
            print(f"{'quantity':<22}" + "".join(f"{s:>14}" for s in summaries))
            for k in keys:
                print(f"{k:<22}" + "".join(f"{_fmt(summaries[s][k]):>14}" for s in summaries))
    if any(s["status"] != "completed" for s in summaries.values()):
        return _interrupted()
    return 0 if all(s["passes"] for s in summaries.values()) else 1


def _cmd_export_model(args: argparse.Namespace) -> int:
    from testbed.config.spacecraft import PRESETS
    from testbed.outputs import check_output_file

    if args.preset not in PRESETS:
        raise UsageError(f"unknown spacecraft preset {args.preset!r}; choose from {sorted(PRESETS)}")
    path = check_output_file(args.path, ".xml")
    from testbed.physics.mjcf import export_model

    with interrupts_held():
        export_model(PRESETS[args.preset], path)
    print(f"wrote {path}")
    return 0


def _cmd_list(args: argparse.Namespace) -> int:
    from testbed.config import SCENARIOS

    width = max(len(n) for n in SCENARIOS)
    for name, scn in SCENARIOS.items():
        print(f"{name:<{width}}  {scn.description}")
    return 0


class _Progress:
    """A one-line progress bar on stderr, drawn only when stderr is a terminal; where a held
    signal stops a loop (:func:`testbed.outputs.raise_if_interrupted`), and the loop's pause
    point ``loop`` for the tests (after the first step)."""

    def __init__(self, label: str):
        self.label = label
        self.enabled = sys.stderr.isatty()
        self._last = -1
        self._paused = False

    def __call__(self, k: int, n: int) -> None:
        if not self._paused:
            self._paused = True
            pause_point("loop")
        raise_if_interrupted()  # a held SIGINT/SIGTERM stops the loop here, between steps
        pct = 100 * k // n
        if not self.enabled or pct == self._last:
            return
        self._last = pct
        bar = "#" * (pct // 4)
        sys.stderr.write(f"\r{self.label} [{bar:<25}] {pct:3d}%  step {k}/{n}")
        if k == n:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _resolve_scenario(ref: str):
    """A registered scenario by name, or a scenario file (``*.toml``)."""
    from testbed.config.files import scenario_from_toml
    from testbed.config import get_scenario

    return scenario_from_toml(ref) if ref.endswith(".toml") else get_scenario(ref)


def _scenario(ref: str, args: argparse.Namespace):
    """The scenario ``ref`` with the command line's --duration, --seed and --plant applied."""
    scn = _resolve_scenario(ref)
    for key in ("duration", "seed", "plant"):
        value = getattr(args, key)
        if value is not None:
            try:
                scn = scn.replace(**{key: value})
            except ValueError as e:
                raise UsageError(f"--{key}: {e}") from None
    return scn


def _start_run(args: argparse.Namespace, *, create: bool):
    """The start of ``testbed run``, and all of ``testbed validate``: the scenario with the
    command line's overrides, every part of the run built (:func:`testbed.run.parts.build_parts`)
    and every output path checked (``create``: make the folders, as the run will). Everything
    a run can refuse before it simulates is refused here, with the same message for both."""
    from testbed.config.files import validated
    from testbed.outputs import check_output_dir, check_output_file, check_output_path, summary_path
    from testbed.run.parts import build_parts

    scn = _scenario(args.scenario, args)
    parts = validated(args.scenario, lambda: build_parts(scn))
    out = check_output_path(args.out or f"runs/{scn.name}-seed{scn.seed}.rrd", create=create)
    check_output_file(summary_path(out), ".json", create=create)
    if args.figures:
        check_output_dir(args.figures, create=create)
    return scn, out, parts


def _cmd_validate(args: argparse.Namespace) -> int:
    from testbed.outputs import summary_path

    scn, out, _ = _start_run(args, create=False)
    print(f"{args.scenario}: valid scenario {scn.name!r} ({scn.estimator.kind} + {scn.planner.kind}, "
          f"{scn.duration:g} s, seed {scn.seed}); a run writes {out} and {summary_path(out)}")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    with interrupts_held():  # the loop polls in its progress callback; the final write completes
        scn, out, parts = _start_run(args, create=True)
        raise_if_interrupted()  # a signal before the simulation leaves the outputs as they were
        from testbed.outputs import summary_path
        from testbed.recording import run_recording_bytes, shell_command
        from testbed.run import run
        from testbed.run.results import summary_lines

        result = run(scn, plant=parts.plant, estimator=parts.estimator, planner=parts.planner,
                     sensors=parts.sensors, progress=_Progress(scn.name))
        # A stopped run is recorded too: what it completed is worth inspecting.
        command = shell_command(["run", args.scenario, "--seed", str(scn.seed), "--duration", repr(scn.duration),
                                 "--plant", scn.plant, "--out", str(out)])
        s = result.summary.to_dict()
        # The recording and the summary beside it, complete or marked with why the run stopped
        # early, renamed into place together once both are written.
        with AtomicFiles() as files:
            files.stage(out, run_recording_bytes(result, scn, command))
            pause_point("write")
            files.stage(summary_path(out), (strict_json(s, indent=2) + "\n").encode())
            files.commit()
        print(f"wrote {out} and {summary_path(out)}", file=sys.stderr)
        if args.figures:
            from testbed.analysis.figures import write_figures

            paths = write_figures(result.summary, result.series, args.figures, scn.paper_figures)
            print(f"wrote {len(paths)} figures to {args.figures}", file=sys.stderr)
        code = 0 if s["status"] == "completed" else 130 if s["status"] == "interrupted" else 1
        if args.json:
            print(strict_json(s))
            return code
        print(f"{s['scenario']} on {s['plant']}: {s['duration_s']:g} s, seed {s['seed']}, "
              f"estimator {s['estimator']}, planner {s['planner']}")
        if code:
            print(f"  status {s['status']} after {s['completed_s']:g} s")
        print("\n".join(summary_lines(s)))
        print(f"  wall time [s]                 {s['wall_s']:.1f}")
    return code


def _cmd_view(args: argparse.Namespace) -> int:
    import subprocess

    from testbed.recording import viewer_command

    argv, url = viewer_command(args.paths, web=args.web, web_port=args.port, grpc_port=args.grpc_port)
    if url:
        print(f"serving the web viewer at {url} (Ctrl-C stops it)", flush=True)
    try:
        return subprocess.run(argv).returncode
    except KeyboardInterrupt:
        return 0  # the usual way to stop the viewer or the server


def _cmd_info(args: argparse.Namespace) -> int:
    from testbed.recording import describe, read_recording

    print(describe(read_recording(args.path)))
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from testbed.outputs import check_not_input, check_output_path

    out = check_output_path(args.out)
    check_not_input(out, args.paths)
    from testbed.recording import shell_command, write_compare_recording

    command = shell_command(["compare", *args.paths, "--out", str(out)])
    with interrupts_held():
        path = write_compare_recording(args.paths, out, command)
    print(f"wrote {path}")
    return 0


def _campaign_progress(done: int, total: int, row: dict) -> None:
    """One line per finished run on stderr: a progress display that is also a log."""
    detail = f"{row['wall_s']:.1f} s" if row["status"] == "completed" else row["error"]
    print(f"[{done:>{len(str(total))}}/{total}] {row['scenario']} run {row['run']}: {row['status']} ({detail})",
          file=sys.stderr, flush=True)


def _cmd_campaign(args: argparse.Namespace) -> int:
    from testbed.campaign.spec import campaign_from_toml
    from testbed.config.files import validated
    from testbed.outputs import check_output_dir
    from testbed.run.parts import build_parts

    campaign = campaign_from_toml(args.path)
    for scn in campaign.scenarios:  # the start of every run, before the dispersions
        validated(f"{args.path}: scenario {scn.name}", lambda scn=scn: build_parts(scn.replace(plant=campaign.plant)))
    out = check_output_dir(args.out or f"runs/campaigns/{campaign.name}")
    if args.scheduler is not None and args.workers is not None:
        raise UsageError("--workers sizes a local cluster; with --scheduler, start the workers where the cluster runs")
    from testbed.campaign.cluster import dask_client
    from testbed.campaign.execute import run_campaign
    from testbed.campaign.store import campaign_lock

    with campaign_lock(out), dask_client(args.scheduler, args.workers) as client:
        if client.dashboard_link:
            print(f"dask dashboard: {client.dashboard_link}", file=sys.stderr)
        result = run_campaign(campaign, out, client, progress=_campaign_progress)
    if result.damaged:
        print(f"re-ran {len(result.damaged)} runs whose result files were damaged: {', '.join(result.damaged)}",
              file=sys.stderr)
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
    from testbed.config import Scenario
    from testbed.config.files import validated
    from testbed.recording import read_recording
    from testbed.run import run
    from testbed.run.parts import build_parts

    # Every source is checked before the first run starts.
    sources = [read_recording(s) if s.endswith(".rrd") else _scenario(s, args) for s in args.sources]
    parts = {i: validated(args.sources[i], lambda s=s: build_parts(s)) for i, s in enumerate(sources)
             if isinstance(s, Scenario)}
    analyses = []
    with interrupts_held():  # each run polls in its progress; an interrupted run is not analysed
        for i, source in enumerate(sources):
            if i not in parts:
                analyses.append(analyse_recording(source))
                continue
            p = parts[i]
            result = run(source, plant=p.plant, estimator=p.estimator, planner=p.planner, sensors=p.sensors,
                         progress=_Progress(source.name))
            status = result.summary.status
            if status != "completed":
                print(f"testbed: {source.name}: run {status} after {result.summary.completed_s:g} s; a partial run "
                      "is not analysed", file=sys.stderr)
                return 130 if status == "interrupted" else 1
            analyses.append(analyse_run(result, source))
        if args.json:
            print(strict_json(analyses))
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
    print(strict_json(out, indent=2) if args.json else format_table(out))
    return 0


def _integer(text: str, low: int, high: int | None = None) -> int:
    try:
        v = int(text)
    except ValueError:
        v = None
    if v is None or v < low or (high is not None and v > high):
        rule = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise argparse.ArgumentTypeError(f"must be an integer {rule}, got {text!r}")
    return v


def _port(text: str) -> int:
    return _integer(text, 1, 65535)


def _seed(text: str) -> int:
    return _integer(text, 0)  # the upper bound is the scenario's (testbed.config.validation.MAX_SEED)


def _count(text: str) -> int:
    return _integer(text, 1, 1024)


def _fmt(v) -> str:
    return str(v) if isinstance(v, (bool, str)) else f"{v:.3e}"


def _run_arguments(p: argparse.ArgumentParser) -> None:
    """The arguments ``testbed run`` and ``testbed validate`` share."""
    p.add_argument("scenario", help="a registered scenario (see `testbed list`) or a scenario file FILE.toml")
    p.add_argument("--duration", type=_positive_seconds, default=None, help="seconds (default: the scenario's, 5000)")
    p.add_argument("--seed", type=_seed, default=None, help="noise seed (default: the scenario's, 0)")
    p.add_argument("--plant", choices=["mujoco", "analytic"], help="truth plant (default: the scenario's, mujoco)")
    p.add_argument("--figures", metavar="DIR", help="write PNG figures into DIR")
    p.add_argument("--out", metavar="PATH.rrd", help="Rerun recording (default runs/<scenario>-seed<N>.rrd); "
                   "the summary goes beside it as PATH.json")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="testbed", description=__doc__.splitlines()[0])
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = p.add_subparsers(dest="command", required=True)

    c = sub.add_parser("crosscheck", help="MuJoCo truth vs the analytic twin, from rest and from a tumble")
    c.add_argument("--duration", type=_positive_seconds, default=5000.0, help="seconds to simulate (default 5000)")
    c.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    c.add_argument("--out", metavar="PATH.rrd", help="also write a Rerun recording of both plants' traces "
                   "(default: none; the cross-check is an acceptance test first)")
    c.set_defaults(func=_cmd_crosscheck)

    sub.add_parser("list", help="show the registered scenarios").set_defaults(func=_cmd_list)

    r = sub.add_parser("run", help="run an identification scenario")
    _run_arguments(r)
    r.add_argument("--json", action="store_true", help="print one JSON summary object on stdout")
    r.set_defaults(func=_cmd_run)

    v = sub.add_parser("view", help="open recordings in the Rerun viewer")
    v.add_argument("paths", nargs="+", metavar="PATH.rrd", help="recordings (several run recordings share a layout)")
    v.add_argument("--web", action="store_true", help="serve the web viewer on localhost and print its URL")
    v.add_argument("--port", type=_port, default=9090, help="web viewer HTTP port with --web (default 9090)")
    v.add_argument("--grpc-port", type=_port, default=9876, help="data port with --web (default 9876)")
    v.set_defaults(func=_cmd_view)

    i = sub.add_parser("info", help="summarise a recording without a viewer")
    i.add_argument("path", metavar="PATH.rrd")
    i.set_defaults(func=_cmd_info)

    m = sub.add_parser("compare", help="overlay run recordings in one recording")
    m.add_argument("paths", nargs="+", metavar="RUN.rrd", help="recordings written by `testbed run`")
    m.add_argument("--out", metavar="PATH.rrd", default="runs/compare.rrd", help="default runs/compare.rrd")
    m.set_defaults(func=_cmd_compare)

    v = sub.add_parser("validate", help="check a scenario file (or name) without running it: what `testbed run` "
                       "with the same arguments would refuse before simulating")
    _run_arguments(v)
    v.set_defaults(func=_cmd_validate)

    g = sub.add_parser("campaign", help="Monte Carlo campaign of dispersed runs on Dask (resumes when re-run)")
    g.add_argument("path", metavar="FILE.toml", help="campaign file (format: docs/campaigns.md)")
    g.add_argument("--scheduler", metavar="ADDRESS", help="submit to an existing Dask scheduler, e.g. tcp://host:8786 "
                   "(default: a local cluster on 127.0.0.1)")
    g.add_argument("--workers", type=_count, default=None, help="local worker processes (default: one per core)")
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
    d.add_argument("--json", action="store_true", help="print a JSON list, one object per source")
    d.set_defaults(func=_cmd_identifiability)

    b = sub.add_parser("bench", help="performance benchmark: RH-NME planner, case-3 run vs the physics floor, scaling")
    b.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    b.add_argument("--repeat", type=_count, default=1, help="end-to-end case-3 runs (median), default 1")
    b.add_argument("--quick", action="store_true", help="short durations: checks the benchmark runs, numbers not quotable")
    b.set_defaults(func=_cmd_bench)

    e = sub.add_parser("export-model", help="write a spacecraft preset as MJCF")
    e.add_argument("preset", help="spacecraft preset name (paper, realizable)")
    e.add_argument("path", help="output .xml path")
    e.set_defaults(func=_cmd_export_model)
    return p


def _interrupted() -> int:
    print("testbed: interrupted", file=sys.stderr)
    return 130


def single_threaded_blas() -> None:
    """One BLAS thread, unless the user set OPENBLAS_NUM_THREADS: a run is many tiny (<= 12 x 12)
    linear-algebra calls, where BLAS threads only add overhead (about 6x slower on 2 cores)."""
    if "OPENBLAS_NUM_THREADS" not in os.environ:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1, user_api="blas")


def _warning_line(message, category, filename, lineno, line=None) -> str:
    return f"testbed: warning: {message}\n"  # one line in the user's words, not the source location


def main(argv: list[str] | None = None) -> int:
    # First of all: SIGINT and SIGTERM become KeyboardInterrupt, handled below, imports included.
    previous = install_interrupt_handlers()
    format_warning, warnings.formatwarning = warnings.formatwarning, _warning_line
    try:
        return _main(argv)
    finally:
        warnings.formatwarning = format_warning
        restore_handlers(previous)


def _main(argv: list[str] | None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except KeyboardInterrupt:
        return _interrupted()
    try:
        pause_point("imports")
        single_threaded_blas()
        return args.func(args)
    except KeyboardInterrupt:
        return _interrupted()
    except (UsageError, ValueError, FileNotFoundError) as e:
        if args.debug:
            raise
        print(f"testbed: error: {e}", file=sys.stderr)
        return 2
    except (RuntimeError, OSError, MemoryError) as e:
        if args.debug:
            raise
        print(f"testbed: error: {e or 'out of memory'}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
