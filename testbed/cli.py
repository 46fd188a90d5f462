"""Command line: ``testbed SUBCOMMAND ...`` (also ``python -m testbed``).

Errors print one line on stderr and exit 2 (bad usage or input, refused before any
simulation) or 1 (failure at run time); ``--debug`` shows the traceback instead. An
existing output file is never overwritten unless ``--force`` is given. SIGINT and SIGTERM
exit 130 and never leave a broken output file (:mod:`testbed.outputs`). Progress bars (tqdm)
go to stderr when it is a terminal, and not with ``--quiet``.

Longer than the other modules (about 800 lines) for a reason: one short function per
subcommand, the parser that names them and the help text with examples, kept together so
that every exit code, output path and error path of the command line is in one place. Only
the standard library and :mod:`testbed.outputs` are imported before the command runs, so
that a signal during the imports is handled like any other.
"""

from __future__ import annotations

import argparse
import contextlib
import ipaddress
import math
import os
import signal
import sys
import warnings
from pathlib import Path

from testbed.outputs import AtomicFiles, guard_stdout, os_error_line, replacing, strict_json
from testbed.signals import (hold_interrupts, install_interrupt_handlers, interrupts_held, pause_point,
                             raise_if_interrupted, restore_handlers, signal_received)

FIGURE_FORMATS = ("png", "svg", "pdf")  # testbed.analysis.figures.FORMATS, without importing matplotlib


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


def _refuse_existing(paths, force: bool) -> None:
    """Bad usage (exit 2) where an output is already there, unless ``--force``: a second run
    must not silently replace the first one's results."""
    existing = [str(p) for p in paths if Path(p).exists()]
    if existing and not force:
        more = f" (and {len(existing) - 1} more)" if len(existing) > 1 else ""
        raise UsageError(f"output {existing[0]}{more} exists; pass --force to overwrite, or write elsewhere")


def _seconds_tag(duration_s: float) -> str:
    """``5000s``, ``150.5s``: a duration in a file name."""
    return f"{duration_s:.0f}s" if duration_s == int(duration_s) else f"{duration_s:g}s"


def _default_run_path(scn) -> Path:
    """``runs/<scenario>-seed<N>-<duration>s.rrd`` (plus ``-<plant>`` off the MuJoCo truth)."""
    plant = "" if scn.plant == "mujoco" else f"-{scn.plant}"
    return Path("runs") / f"{scn.name}-seed{scn.seed}-{_seconds_tag(scn.duration)}{plant}.rrd"


@contextlib.contextmanager
def _progress(label: str, quiet: bool, unit: str = "step"):
    """A ``progress(done, total)`` callback: where a held SIGINT/SIGTERM stops a loop between
    steps (:func:`testbed.signals.raise_if_interrupted`; the pause point ``loop`` after the first
    step, for the tests), drawing a tqdm bar on stderr when it is a terminal (a log file or a
    pipe stays clean) and not with ``--quiet``."""
    bar, paused = None, False
    draw = not quiet and sys.stderr.isatty()

    def update(done: int, total: int) -> None:
        nonlocal bar, paused
        if not paused:
            paused = True
            pause_point("loop")
        raise_if_interrupted()
        if not draw:
            return
        if bar is None:
            from tqdm import tqdm

            bar = tqdm(total=total, desc=label, unit=unit, file=sys.stderr, dynamic_ncols=True)
        bar.update(done - bar.n)

    try:
        yield update
    finally:
        if bar is not None:
            bar.close()


#: (summary key, row label, unit) of the cross-check table of MuJoCo against the twin
CROSSCHECK_ROWS = (
    ("max_omega_err", "max |omega_mj - omega_an|", "rad/s"), ("max_omega", "max |omega|", "rad/s"),
    ("max_nu_err", "max |nu_mj - nu_an|", "rad/s"), ("max_attitude_err", "max attitude error", "rad"),
    ("momentum_drift_rel", "max |H_N - H_N(0)|, relative", "-"),
    ("max_drive_accel_err", "max drive error", "rad/s^2"), ("mujoco_wall_s", "MuJoCo wall time", "s"),
    ("analytic_wall_s", "analytic wall time", "s"), ("passes", "passes every target", ""),
)
ENGINE_NAMES = {"mujoco": ("MuJoCo", "mj"), "basilisk": ("Basilisk", "bsk"), "analytic": ("analytic", "an")}


def crosscheck_table(summaries: dict, duration_s: float, pair: tuple[str, str] = ("mujoco", "analytic"),
                     title: str | None = None) -> str:
    """The cross-check's summaries of engine ``pair[0]`` against ``pair[1]`` as a text table: a row
    per quantity with its unit and target."""
    from testbed.run.crosscheck import TARGETS

    (name_a, a), (name_b, b) = ENGINE_NAMES[pair[0]], ENGINE_NAMES[pair[1]]
    labels = {"max_omega_err": f"max |omega_{a} - omega_{b}|", "max_nu_err": f"max |nu_{a} - nu_{b}|",
              "mujoco_wall_s": "MuJoCo wall time", "analytic_wall_s": "analytic wall time"}
    rows = [(key, labels.get(key, label), unit) for key, label, unit in CROSSCHECK_ROWS if not key.endswith("_wall_s")]
    rows[-1:-1] = [(f"{e}_wall_s", f"{ENGINE_NAMES[e][0]} wall time", "s") for e in pair]
    targets = {"max_omega_err": f"<= {TARGETS['max_omega_err_rel']:g} x max |omega|",
               "max_nu_err": f"<= {TARGETS['max_nu_err']:g}", "max_attitude_err": f"<= {TARGETS['max_attitude_err']:g}",
               "momentum_drift_rel": f"<= {TARGETS['momentum_drift_rel_tumble']:g} (tumble)"}
    lines = [title or f"{name_a} truth vs {name_b} {'twin' if pair[1] == 'analytic' else 'truth'} over {duration_s:g} s",
             f"{'quantity':<30}{'unit':<9}" + "".join(f"{s:>12}" for s in summaries) + "  target"]
    for key, label, unit in rows:
        lines.append(f"{label:<30}{unit:<9}" + "".join(f"{_fmt(s[key]):>12}" for s in summaries.values())
                     + (f"  {targets[key]}" if key in targets else ""))
    return "\n".join(lines)


def sweep_table(out: dict) -> str:
    """The physics-step sweep as text: per pair and start, each error per step, the observed order
    per interval, the margins and the largest step inside them."""
    from testbed.run.crosscheck import MARGIN

    steps = out["steps"]
    lines = [f"physics-step sweep over {out['duration_s']:g} s, spacecraft {out['spacecraft']!r}; order p per "
             "interval (error ~ dt^p; RK4: 4, a fall of 16x per halving)"]
    for pair, by_start in out["pairs"].items():
        a, b = pair.split("_vs_")
        for start, r in by_start.items():
            lines += ["", f"{ENGINE_NAMES[a][0]} vs {ENGINE_NAMES[b][0]}, from {start}",
                      f"{'dt [s]':<22}" + "".join(f"{dt:>11g}" for dt in steps)]
            for q, errors in r["errors"].items():
                lines.append(f"{q:<22}" + "".join(f"{e:>11.2e}" for e in errors))
                lines.append(f"{'  order p':<22}{'':>5}" + "".join(f"{'-' if p is None else format(p, '.2f'):>11}"
                                                                    for p in r["order"][q]))
            lines.append(f"{'margin (x targets)':<22}" + "".join(f"{m:>11.3g}" for m in r["margin"]))
            largest = r["largest_step"]
            lines.append(f"largest step {MARGIN:g}x inside the targets: "
                         + ("none" if largest is None else f"{largest:g} s"))
    return "\n".join(lines)


def _crosscheck_spacecraft(args: argparse.Namespace):
    """The spacecraft of the cross-check: ``--model`` (an MJCF file), ``--spacecraft`` (a preset,
    or the spacecraft of a scenario, name or FILE.toml), else the paper's (realizable for Basilisk,
    which refuses the paper's inertia)."""
    from testbed.config.spacecraft import PRESETS

    if args.model is not None and args.spacecraft is not None:
        raise UsageError("give --model or --spacecraft, not both")
    if args.model is not None:
        from testbed.config.mjcf_reader import read_mjcf

        return read_mjcf(args.model)
    if args.spacecraft is None:
        return PRESETS["paper" if args.engine == "mujoco" else "realizable"]
    if args.spacecraft in PRESETS:
        return PRESETS[args.spacecraft]
    try:
        return _resolve_scenario(args.spacecraft).spacecraft
    except ValueError as e:
        raise UsageError(f"--spacecraft {args.spacecraft!r}: not a preset ({', '.join(PRESETS)}), and as a scenario: "
                         f"{e}") from None


def _cmd_crosscheck(args: argparse.Namespace) -> int:
    from testbed.run.crosscheck import run_crosscheck, run_three_way, sweep

    if args.out is not None and (args.engine != "mujoco" or args.dt_sweep):
        raise UsageError("--out records the MuJoCo cross-check: leave out --engine basilisk and --dt-sweep")
    out = None
    if args.out is not None:
        from testbed.outputs import check_output_path

        out = check_output_path(args.out)
        _refuse_existing([out], args.force)
    cfg = _crosscheck_spacecraft(args)
    if args.dt_sweep:
        result = sweep(args.duration, cfg, args.engine)
        print(strict_json(result, indent=2) if args.json else sweep_table(result))
        return 0 if all(s["passes"] for by_start in result["pairs"].values() for r in by_start.values()
                        for s in r["summaries"]) else 1
    if args.engine == "basilisk":
        results = run_three_way(args.duration, cfg, args.dt)
        if args.json:
            print(strict_json(results, indent=2))
        else:
            step = "its own physics step" if args.dt is None else f"physics step {args.dt:g} s"
            print(f"Basilisk, MuJoCo and the analytic twin over {args.duration:g} s, spacecraft {cfg.name!r}, {step}")
            for pair, summaries in results.items():
                print("\n" + crosscheck_table(summaries, args.duration, tuple(pair.split("_vs_"))))
        return 0 if all(s["passes"] for by_start in results.values() for s in by_start.values()) else 1
    with interrupts_held():  # the cross-check polls in its progress; the write completes
        with _progress("crosscheck", args.quiet) as progress:
            summaries, traces = run_crosscheck(args.duration, cfg, args.dt, progress=progress)
        if out is not None:
            from testbed.recording import shell_command, write_crosscheck_recording

            options = [*([] if args.model is None else ["--model", args.model]),
                       *([] if args.spacecraft is None else ["--spacecraft", args.spacecraft]),
                       *([] if args.dt is None else ["--dt", repr(args.dt)])]
            command = shell_command(["crosscheck", "--duration", repr(args.duration), *options, "--out", str(out)])
            print(f"wrote {write_crosscheck_recording(summaries, traces, out, command)}", file=sys.stderr)
        print(strict_json(summaries, indent=2) if args.json else crosscheck_table(summaries, args.duration))
    if any(s["status"] != "completed" for s in summaries.values()):
        return _interrupted()
    return 0 if all(s["passes"] for s in summaries.values()) else 1


def _cmd_export_model(args: argparse.Namespace) -> int:
    from testbed.config.spacecraft import PRESETS
    from testbed.outputs import check_output_file

    if args.preset not in PRESETS:
        raise UsageError(f"unknown spacecraft preset {args.preset!r}; choose from {sorted(PRESETS)}")
    path = check_output_file(args.path, ".xml")
    _refuse_existing([path], args.force)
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


def _resolve_scenario(ref: str, model: str | None = None):
    """A registered scenario by name, or a scenario file (``*.toml``); ``model``, an MJCF file
    (``--model``), replaces its spacecraft as the truth."""
    from testbed.config.files import is_scenario_file, scenario_from_toml
    from testbed.config import get_scenario

    scn = scenario_from_toml(ref) if is_scenario_file(ref) else get_scenario(ref)
    if model is None:
        return scn
    from testbed.config.mjcf_reader import read_mjcf

    spacecraft = read_mjcf(model)
    try:
        return scn.replace(spacecraft=spacecraft)
    except ValueError as e:
        raise UsageError(f"--model {model}: {e} (give [estimator] theta0 for these wheels "
                         "in a scenario file)") from None


def _scenario(ref: str, args: argparse.Namespace):
    """The scenario ``ref`` with the command line's --model, --duration, --seed and --plant applied."""
    scn = _resolve_scenario(ref, args.model)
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
    a run can refuse before it simulates is refused here, with the same message for both.

    Returns the scenario, its parts and the output paths: recording, summary, figures folder.
    """
    from testbed.config.files import validated
    from testbed.outputs import check_output_dir, check_output_file, check_output_path, summary_path
    from testbed.run.parts import build_parts

    scn = _scenario(args.scenario, args)
    parts = validated(args.scenario, lambda: build_parts(scn))
    out = check_output_path(args.out or _default_run_path(scn), create=create)
    summary = check_output_file(summary_path(out), ".json", create=create)
    figures = [] if args.figures is None else [check_output_dir(args.figures, create=create)]
    # Figure names depend on what the run logs: any figure of this recording counts.
    _refuse_existing([out, summary, *(p for f in figures for p in sorted(f.glob(f"{out.stem}_*.png")))], args.force)
    return scn, parts, out, summary


def _cmd_validate(args: argparse.Namespace) -> int:
    scn, _, out, summary = _start_run(args, create=False)
    print(f"{args.scenario}: valid scenario {scn.name!r} ({scn.estimator.kind} + {scn.planner.kind}, "
          f"{scn.duration:g} s, seed {scn.seed}); a run writes {out} and {summary}")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    with interrupts_held():  # the loop polls in its progress callback; the final write completes
        scn, parts, out, summary_path = _start_run(args, create=True)
        raise_if_interrupted()  # a signal before the simulation leaves the outputs as they were
        from testbed.recording import run_recording_bytes, shell_command
        from testbed.run import run
        from testbed.run.results import summary_lines

        with _progress(scn.name, args.quiet) as progress:
            result = run(scn, plant=parts.plant, estimator=parts.estimator, planner=parts.planner,
                         sensors=parts.sensors, progress=progress)
        # A stopped run is recorded too: what it completed is worth inspecting.
        model = [] if args.model is None else ["--model", args.model]
        command = shell_command(["run", args.scenario, "--seed", str(scn.seed), "--duration", repr(scn.duration),
                                 "--plant", scn.plant, *model, "--out", str(out)])
        s = result.summary.to_dict()
        # The recording and the summary beside it, complete or marked with why the run stopped
        # early, renamed into place together once both are written.
        with AtomicFiles() as files:
            files.stage(out, run_recording_bytes(result, scn, command))
            pause_point("write")
            files.stage(summary_path, (strict_json(s, indent=2) + "\n").encode())
            files.commit()
        print(f"wrote {out}\nwrote {summary_path}", file=sys.stderr)
        if args.figures:
            from testbed.analysis.figures import write_figures
            from testbed.recording import read_recording

            paths = write_figures([read_recording(out)], args.figures)  # from the recording, as `testbed figures`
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


def _recording(path: str):
    """The recording at ``path``, a regular file (a FIFO would block the reader)."""
    from testbed.inputs import regular_file
    from testbed.recording import read_recording

    return read_recording(regular_file(path, "recording"))


def _cmd_info(args: argparse.Namespace) -> int:
    from testbed.recording import describe

    print(describe(_recording(args.path)))
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from testbed.inputs import regular_file
    from testbed.outputs import check_not_input, check_output_path
    from testbed.recording import compare_name, shell_command, write_compare_recording

    for path in args.paths:
        regular_file(path, "recording")
    out = check_output_path(args.out or Path(args.paths[0]).parent / f"compare_{compare_name(args.paths)}.rrd")
    check_not_input(out, args.paths)  # not even with --force: it would replace a run's recording
    _refuse_existing([out], args.force)
    command = shell_command(["compare", *args.paths, "--out", str(out)])
    with interrupts_held():
        path = write_compare_recording(args.paths, out, command)
    print(f"wrote {path}")
    return 0


def _cmd_figures(args: argparse.Namespace) -> int:
    from testbed.analysis.figures import build_figures, save_figures

    from testbed.outputs import check_output_dir

    out = check_output_dir(args.out)
    figures = build_figures([_recording(p) for p in args.paths])
    _refuse_existing([out / f"{stem}.{args.format}" for stem in figures], args.force)
    with interrupts_held():
        paths = save_figures(figures, out, args.format)
    for path in paths:
        print(f"wrote {path}")
    return 0


def _campaign_progress(bar):
    """The campaign's ``progress(done, total, row)``: advances ``bar`` (a :func:`_progress`
    callback or None) and always reports a failed run, which is news rather than progress."""

    def progress(done: int, total: int, row: dict) -> None:
        if row["status"] != "completed":
            from tqdm import tqdm

            tqdm.write(f"{row['scenario']} run {row['run']}: {row['status']} ({row['error']})", file=sys.stderr)
        if bar is not None:
            bar(done, total)

    return progress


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
        with _progress(campaign.name, args.quiet, unit="run") as bar:
            result = run_campaign(campaign, out, client, progress=_campaign_progress(bar))
    if result.damaged:
        print(f"re-ran {len(result.damaged)} runs whose result files could not be trusted (moved to "
              f"{out / 'damaged'}): {', '.join(result.damaged)}",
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
    from testbed.run import run
    from testbed.run.parts import build_parts

    # Every source is checked before the first run starts.
    sources = [_recording(s) if s.endswith(".rrd") else _scenario(s, args) for s in args.sources]
    parts = {i: validated(args.sources[i], lambda s=s: build_parts(s)) for i, s in enumerate(sources)
             if isinstance(s, Scenario)}
    analyses = []
    with interrupts_held():  # each run polls in its progress; an interrupted run is not analysed
        for i, source in enumerate(sources):
            if i not in parts:
                analyses.append(analyse_recording(source))
                continue
            p = parts[i]
            with _progress(source.name, args.quiet) as progress:
                result = run(source, plant=p.plant, estimator=p.estimator, planner=p.planner, sensors=p.sensors,
                             progress=progress)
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


def _count(text: str) -> int:
    return _integer(text, 1, 1024)


def _address(text: str) -> str:
    try:
        return str(ipaddress.ip_address(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an IPv4 or IPv6 address (127.0.0.1, 0.0.0.0, ::), got {text!r}") from None


def _seed(text: str) -> int:
    return _integer(text, 0)  # the upper bound is the scenario's (testbed.config.validation.MAX_SEED)


def _fmt(v) -> str:
    return str(v) if isinstance(v, (bool, str)) else f"{v:.3e}"


DESCRIPTION = """\
Reaction-wheel spin-axis identification by null motion excitation (Weiss, Leve,
Kolmanovsky, Jah 2015): a MuJoCo spacecraft as the truth, an analytic twin, RLS and the
gradient law, and the paper's planners.

Errors print one line on stderr and exit 2 (bad usage or input) or 1 (failure at run
time); 130 when interrupted. An existing output is never overwritten without --force.
Progress bars go to stderr when it is a terminal (not with --quiet)."""

EXAMPLES = {
    "testbed": """\
typical workflow:
  testbed list                                   the registered scenarios
  testbed run paper-case3 --duration 1000        runs/paper-case3-seed0-1000s.rrd and .json
  testbed view runs/paper-case3-seed0-1000s.rrd --web
  testbed run paper-case2 --duration 1000
  testbed compare runs/paper-case2-seed0-1000s.rrd runs/paper-case3-seed0-1000s.rrd
  testbed figures runs/paper-case2-seed0-1000s.rrd runs/paper-case3-seed0-1000s.rrd --out figures

`testbed SUBCOMMAND --help` shows the options and examples of one subcommand.""",
    "list": "example:\n  testbed list",
    "run": """\
Writes the recording (default runs/<scenario>-seed<N>-<duration>s.rrd, -<plant> appended off
the MuJoCo truth) and the summary JSON beside it (same name, .json); both paths are printed
on stderr. With --figures DIR the figures of `testbed figures` (PNG) go into DIR.

examples:
  testbed run paper-case3                        5000 s: runs/paper-case3-seed0-5000s.rrd
  testbed run paper-case3 --duration 300 --seed 2 --figures figures/case3
  testbed run examples/case3_long_horizon.toml --plant analytic
  testbed run paper-case3 --model models/paper_spacecraft.xml --duration 300
  testbed run paper-case1 --duration 100 --json --quiet > case1.json""",
    "view": """\
examples:
  testbed view runs/paper-case3-seed0-5000s.rrd
  testbed view runs/paper-case3-seed0-5000s.rrd --web --port 9090""",
    "info": "example:\n  testbed info runs/paper-case3-seed0-5000s.rrd",
    "compare": """\
The default output is compare_<A>_vs_<B>.rrd beside the first recording, A and B their
file names.

examples:
  testbed compare runs/paper-case2-seed0-5000s.rrd runs/paper-case3-seed0-5000s.rrd
      writes runs/compare_paper-case2-seed0-5000s_vs_paper-case3-seed0-5000s.rrd
  testbed compare runs/a.rrd runs/b.rrd runs/c.rrd --out runs/abc.rrd""",
    "figures": """\
One run recording: a figure per quantity (bus and wheel rates, parameter error and its
components, axis errors [deg], true and estimated axes, momentum error, excitation, rho,
trace P, max 1-sigma, Gram eigenvalues). Several run recordings: the same figures
overlaid, a colour per run, plus the side-by-side comparison. A compare recording: the
comparison. A cross-check recording: MuJoCo minus analytic per start, with the targets.
Files: DIR/<recording name>_<figure>.<format> (several runs: the names joined by _vs_).

examples:
  testbed figures runs/paper-case3-seed0-5000s.rrd
  testbed figures runs/paper-case2-seed0-5000s.rrd runs/paper-case3-seed0-5000s.rrd --out figures/cmp
  testbed figures runs/crosscheck.rrd --format pdf""",
    "validate": """\
Everything `testbed run` with the same arguments would refuse before it simulates (the
scenario, its parts, the output paths), refused with the same message; nothing is run or
written.

examples:
  testbed validate examples/case3_long_horizon.toml
  testbed validate paper-case3 --duration 300 --out runs/case3.rrd""",
    "crosscheck": """\
The text output is a table, a row per quantity with its unit and target; exit 1 when a
target is missed. --engine basilisk checks Basilisk, MuJoCo and the twin pair by pair (on
the realizable spacecraft unless told otherwise: Basilisk refuses the paper's inertia).
--dt-sweep runs the cross-check at each physics step 0.005 .. 0.1 s with the observed order
of convergence and the largest step 100x inside the targets.

examples:
  testbed crosscheck --duration 1000
  testbed crosscheck --duration 1000 --out runs/crosscheck.rrd
  testbed crosscheck --json --quiet > crosscheck.json
  testbed crosscheck --model examples/models/pyramid_spacecraft.xml --duration 1000
  testbed crosscheck --engine basilisk --duration 1000
  testbed crosscheck --dt-sweep --duration 1000""",
    "campaign": """\
examples:
  testbed campaign examples/campaign_paper_methods.toml --workers 2
  testbed campaign examples/campaign_paper_methods.toml --scheduler tcp://host:8786
  testbed report runs/campaigns/paper-methods""",
    "report": "example:\n  testbed report runs/campaigns/paper-methods --out reports/paper-methods",
    "identifiability": """\
examples:
  testbed identifiability runs/paper-case3-seed0-5000s.rrd
  testbed identifiability paper-fig18 paper-case3 --duration 1000""",
    "bench": "examples:\n  testbed bench --quick\n  testbed bench --repeat 3 --json",
    "export-model": "example:\n  testbed export-model paper models/paper.xml",
}


MODEL_HELP = "an MJCF spacecraft as the truth (conventions: docs/truth-model.md)"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="testbed", description=DESCRIPTION, epilog=EXAMPLES["testbed"],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = p.add_subparsers(dest="command", required=True, metavar="SUBCOMMAND")

    def command(name: str, help: str, func):
        c = sub.add_parser(name, help=help, description=help[0].upper() + help[1:] + ".", epilog=EXAMPLES[name],
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        c.set_defaults(func=func)
        return c

    def outputs(c, progress: bool = True):
        c.add_argument("--force", action="store_true", help="overwrite existing output files")
        if progress:
            c.add_argument("--quiet", action="store_true", help="no progress bar")

    c = command("crosscheck", "the truth engines vs the analytic twin, from rest and from a tumble", _cmd_crosscheck)
    c.add_argument("--duration", type=_positive_seconds, default=5000.0, metavar="S", help="seconds to simulate (default 5000)")
    c.add_argument("--engine", choices=["mujoco", "basilisk"], default="mujoco",
                   help="mujoco (default): MuJoCo vs the twin; basilisk: Basilisk, MuJoCo and the twin, pair by pair "
                   '(needs pip install -e ".[basilisk]")')
    c.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    c.add_argument("--model", metavar="PATH.xml", help=MODEL_HELP + " (default: the paper's spacecraft)")
    c.add_argument("--spacecraft", metavar="PRESET|SCENARIO", help="a spacecraft preset (paper, realizable) or the "
                   "spacecraft of a scenario (name or FILE.toml) (default: paper; realizable for --engine basilisk)")
    step = c.add_mutually_exclusive_group()
    step.add_argument("--dt", type=_positive_seconds, default=None, metavar="S",
                      help="physics step [s] (default: the model's own, 0.01 for a preset)")
    step.add_argument("--dt-sweep", action="store_true", help="run at each physics step 0.005 .. 0.1 s: errors, observed "
                      "order, the largest step 100x inside the targets")
    c.add_argument("--out", metavar="PATH.rrd", help="also write a Rerun recording of both plants' traces "
                   "(default: none; the cross-check is an acceptance test first)")
    outputs(c)

    command("list", "show the registered scenarios", _cmd_list)

    def run_arguments(c):
        """The arguments `testbed run` and `testbed validate` share: validate checks what run would refuse."""
        c.add_argument("scenario", help="a registered scenario (see `testbed list`) or a scenario file FILE.toml")
        c.add_argument("--duration", type=_positive_seconds, default=None, metavar="S",
                       help="seconds (default: the scenario's, 5000)")
        c.add_argument("--seed", type=_seed, default=None, metavar="N", help="noise seed (default: the scenario's, 0)")
        c.add_argument("--plant", choices=["mujoco", "analytic", "basilisk"],
                       help='truth plant (default: the scenario\'s, mujoco; basilisk needs pip install -e ".[basilisk]")')
        c.add_argument("--model", metavar="PATH.xml", help=MODEL_HELP + " (default: the scenario's spacecraft)")
        c.add_argument("--figures", metavar="DIR", help="also write the run's figures (PNG) into DIR")
        c.add_argument("--out", metavar="PATH.rrd", help="Rerun recording (default runs/<scenario>-seed<N>-<duration>s.rrd); "
                       "the summary goes beside it as PATH.json")

    r = command("run", "run an identification scenario", _cmd_run)
    run_arguments(r)
    r.add_argument("--json", action="store_true", help="print one JSON summary object on stdout")
    outputs(r)

    v = command("view", "open recordings in the Rerun viewer", _cmd_view)
    v.add_argument("paths", nargs="+", metavar="PATH.rrd", help="recordings (several run recordings share a layout)")
    v.add_argument("--web", action="store_true", help="serve the web viewer and print its URL")
    v.add_argument("--port", type=_port, default=9090, help="web viewer HTTP port with --web (default 9090)")
    v.add_argument("--grpc-port", type=_port, default=9876, help="data port with --web (default 9876)")
    v.add_argument("--bind", metavar="ADDRESS", type=_address, default="127.0.0.1",
                   help="address the viewer listens on (default 127.0.0.1; 0.0.0.0 for every interface)")

    i = command("info", "summarise a recording without a viewer", _cmd_info)
    i.add_argument("path", metavar="PATH.rrd")

    m = command("compare", "overlay run recordings in one recording", _cmd_compare)
    m.add_argument("paths", nargs="+", metavar="RUN.rrd", help="recordings written by `testbed run`")
    m.add_argument("--out", metavar="PATH.rrd", help="default compare_<A>_vs_<B>.rrd beside the first recording")
    outputs(m, progress=False)

    f = command("figures", "figures of run, compare and cross-check recordings", _cmd_figures)
    f.add_argument("paths", nargs="+", metavar="RECORDING.rrd", help="recordings; several runs are overlaid")
    f.add_argument("--out", metavar="DIR", default="figures", help="folder for the figures (default figures)")
    f.add_argument("--format", choices=FIGURE_FORMATS, default="png", help="file format (default png)")
    outputs(f, progress=False)

    v = command("validate", "check a scenario file (or name) without running it: what `testbed run` with the same "
                "arguments would refuse before simulating", _cmd_validate)
    run_arguments(v)
    outputs(v, progress=False)

    g = command("campaign", "Monte Carlo campaign of dispersed runs on Dask (resumes when re-run)", _cmd_campaign)
    g.add_argument("path", metavar="FILE.toml", help="campaign file (format: docs/campaigns.md)")
    g.add_argument("--scheduler", metavar="ADDRESS", help="submit to an existing Dask scheduler, e.g. tcp://host:8786 "
                   "(default: a local cluster on 127.0.0.1)")
    g.add_argument("--workers", type=_count, default=None, help="local worker processes (default: one per core)")
    g.add_argument("--out", metavar="DIR", help="campaign directory (default runs/campaigns/<name>)")
    g.add_argument("--quiet", action="store_true", help="no progress bar (failed runs are still reported)")

    t = command("report", "percentile table and fan chart of a campaign's results", _cmd_report)
    t.add_argument("campaign_dir", metavar="CAMPAIGN_DIR", help="directory written by `testbed campaign`")
    t.add_argument("--out", metavar="DIR", help="where report.md and param_error_fan.png go (default CAMPAIGN_DIR)")
    outputs(t, progress=False)

    d = command("identifiability", "what a run's wheel rates can teach about the axes: information "
                "eigen-structure, wheel directions x bus axes", _cmd_identifiability)
    d.add_argument("sources", nargs="+", metavar="SCENARIO|FILE.toml|RUN.rrd",
                   help="scenarios to run (several: compared side by side) or run recordings to read")
    d.add_argument("--duration", type=_positive_seconds, default=None, metavar="S", help="seconds (default: the scenario's)")
    d.add_argument("--seed", type=_seed, default=None, metavar="N", help="noise seed (default: the scenario's)")
    d.add_argument("--plant", choices=["mujoco", "analytic", "basilisk"], help="truth plant (default: the scenario's, "
                   "mujoco)")
    d.add_argument("--model", metavar="PATH.xml", help=MODEL_HELP + " for the scenarios run (default: theirs)")
    d.add_argument("--json", action="store_true", help="print a JSON list, one object per source")
    d.add_argument("--quiet", action="store_true", help="no progress bar")

    b = command("bench", "performance benchmark: RH-NME planner, case-3 run vs the physics floor, scaling", _cmd_bench)
    b.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    b.add_argument("--repeat", type=_count, default=1,
                   help="end-to-end case-3 runs and loop-overhead runs (median of each), default 1")
    b.add_argument("--quick", action="store_true", help="short durations: checks the benchmark runs, numbers not quotable")

    e = command("export-model", "write a spacecraft preset as MJCF", _cmd_export_model)
    e.add_argument("preset", help="spacecraft preset name (paper, realizable)")
    e.add_argument("path", help="output .xml path")
    outputs(e, progress=False)
    return p


def _interrupted() -> int:
    hold_interrupts()  # a second signal must not break the ending
    print("testbed: interrupted", file=sys.stderr)
    return 130


def single_threaded_blas() -> None:
    """One BLAS thread, unless the user set OPENBLAS_NUM_THREADS: a run is many tiny (<= 12 x 12)
    linear-algebra calls, where BLAS threads only add overhead (about 6x slower on 2 cores)."""
    if "OPENBLAS_NUM_THREADS" not in os.environ:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1, user_api="blas")


def _one_line_warning(message, category, filename, lineno, line=None) -> str:
    """Warnings as one line on stderr, like the errors (no source line)."""
    return f"testbed: warning: {message}\n"


def main(argv: list[str] | None = None) -> int:
    """The program (``argv`` None: ``sys.argv``), or one command run in-process (``argv`` given)."""
    # First of all: SIGINT, SIGTERM and SIGHUP become KeyboardInterrupt, handled below, imports included.
    previous = install_interrupt_handlers()
    format_warning, warnings.formatwarning = warnings.formatwarning, _one_line_warning
    stdout = sys.stdout
    try:
        return _main(argv)
    except KeyboardInterrupt:  # a second signal while the first one was being reported
        return 130
    finally:
        warnings.formatwarning, sys.stdout = format_warning, stdout
        # The program is done and about to exit with its status: a signal now changes nothing.
        restore_handlers(previous if argv is not None else dict.fromkeys(previous, signal.SIG_IGN))


def _quiet_matplotlib_cache_notice() -> None:
    """Matplotlib logs a paragraph when its config folder is read-only (it then uses a temporary
    one, which works): nothing the user of a command has to act on."""
    import logging

    logging.getLogger("matplotlib").addFilter(lambda r: not str(r.msg).startswith("Matplotlib created a temporary"))


def _error_line(e: Exception) -> str:
    return os_error_line(e) if isinstance(e, OSError) and e.errno is not None else str(e) or "out of memory"


def _main(argv: list[str] | None) -> int:
    args = None
    try:
        args = build_parser().parse_args(argv)
        guard_stdout()
        _quiet_matplotlib_cache_notice()
        with replacing(getattr(args, "force", False)):
            pause_point("imports")
            single_threaded_blas()
            code = args.func(args)
            sys.stdout.flush()  # a full disk behind a redirection is this command's failure
    except KeyboardInterrupt:
        return _interrupted()
    except BrokenPipeError:  # the reader of stdout went away (`| head`): nothing left to tell it
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit
        return 141  # as a program stopped by SIGPIPE
    except Exception as e:
        if signal_received():  # a library turned the KeyboardInterrupt into its own error (ImportError, ...)
            return _interrupted()
        if args is None or args.debug or not isinstance(e, (ValueError, RuntimeError, OSError, MemoryError)):
            raise
        print(f"testbed: error: {_error_line(e)}", file=sys.stderr)
        # Bad usage or input (a taken output name included) is refused before any work: exit 2.
        return 2 if isinstance(e, (ValueError, FileNotFoundError)) else 1
    return _interrupted() if signal_received() and code != 130 else code


if __name__ == "__main__":
    sys.exit(main())
