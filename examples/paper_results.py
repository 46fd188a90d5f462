"""Regenerate the single-run results tables of the documentation (docs/results.md,
docs/beyond-the-paper.md, docs/truth-model.md) from the command line alone.

Every number comes from ``testbed run NAME --json --out DIR/NAME.rrd`` (run as
``python -m testbed`` with this interpreter): the JSON summary it writes beside the
recording, and for time series the recording itself, read with
:func:`testbed.recording.read_recording`. The identifiability tables come from
``testbed identifiability DIR/NAME.rrd --json`` on those recordings and the truth table from
``testbed crosscheck --json``. The tables are printed as markdown on stdout, each with a
header line giving the seed, the duration, the plant and the command; progress goes to stderr.

Usage::

    python examples/paper_results.py                       # everything: 5000 s, seed 0, MuJoCo
    python examples/paper_results.py --duration 200 --only summary   # a quick check
    python examples/paper_results.py --reuse               # reuse finished runs in --out

Tables (``--only`` takes these names, repeatable): summary, theta-error, h-error,
identifiability, errors-in-variables, unit-axes, unknown-H, noise-free, crosscheck.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

PAPER_RUNS = ("paper-case1", "paper-case2", "paper-case3", "paper-fig18")
EIV_RUNS = ("paper-case3", "paper-case3-true-rates", "paper-case3-bc",
            "paper-fig18", "paper-fig18-true-rates", "paper-fig18-bc")
LABELS = {"paper-case1": "case 1", "paper-case2": "case 2", "paper-case3": "case 3", "paper-fig18": "Fig. 18"}
THETA_TIMES_S = (0.0, 500.0, 1000.0, 2000.0, 3000.0, 5000.0)
H_WINDOWS_S = ((0.0, 100.0), (100.0, 1000.0), (1000.0, 2500.0), (2500.0, 5000.0))
UNKNOWN_H_TIMES_S = (100.0, 1000.0, 5000.0)
NOISE_FREE_DURATION_S = 2000.0
NOISE_FREE_WINDOWS_S = ((0.0, 100.0), (100.0, 1000.0), (1000.0, 2000.0))

# Scenario files written into the output directory (testbed run FILE.toml).
SCENARIO_FILES = {
    # The augmented filter's run with H_N known, for comparison: plain RLS from the same tumble.
    "tumble-known-H": 'base = "tumble-unknown-H"\nname = "tumble-known-H"\n\n[estimator]\nkind = "rls"\n',
    # Case 1 with noise-free measurements: no gyro noise, true wheel rates in the regressor.
    "paper-case1-noise-free": ('base = "paper-case1"\nname = "paper-case1-noise-free"\n\n'
                               '[sensors]\nsigma_gyro = 0.0\n\n[estimator]\nregressor_rates = "true"\n'),
}

TABLES = ("summary", "theta-error", "h-error", "identifiability", "errors-in-variables", "unit-axes",
          "unknown-H", "noise-free", "crosscheck")


class Runner:
    """Runs ``testbed run`` once per (name, duration) and keeps the summaries.

    Parameters
    ----------
    out_dir : Path
        Where recordings, summaries and scenario files go.
    seed : int
        Noise seed of every run.
    reuse : bool
        Skip a run whose summary in ``out_dir`` is complete and has the same seed and duration.
    """

    def __init__(self, out_dir: Path, seed: int, reuse: bool):
        self.out_dir, self.seed, self.reuse = out_dir, seed, reuse
        self.summaries: dict[tuple[str, float], dict] = {}
        self.wall_s = 0.0

    def path(self, name: str, duration: float, default_duration: float) -> Path:
        tag = "" if duration == default_duration else f"-{duration:g}s"
        return self.out_dir / f"{name}{tag}.rrd"

    def command(self, name: str, duration: float, default_duration: float = 5000.0) -> list[str]:
        """The ``testbed`` arguments of one run (the scenario files live in ``out_dir``)."""
        source = str(self.out_dir / f"{name}.toml") if name in SCENARIO_FILES else name
        return ["run", source, "--seed", str(self.seed), "--duration", f"{duration:g}", "--plant", "mujoco",
                "--json", "--out", str(self.path(name, duration, default_duration))]

    def run(self, name: str, duration: float, default_duration: float = 5000.0) -> dict:
        """The JSON summary of ``name`` run for ``duration`` seconds (run it if needed)."""
        key = (name, duration)
        if key in self.summaries:
            return self.summaries[key]
        rrd = self.path(name, duration, default_duration)
        json_path = rrd.with_suffix(".json")
        if self.reuse and rrd.is_file() and json_path.is_file():
            s = json.loads(json_path.read_text())
            if s.get("status") == "completed" and s.get("seed") == self.seed and s.get("duration_s") == duration:
                self.summaries[key] = s
                return s
        if name in SCENARIO_FILES:
            (self.out_dir / f"{name}.toml").write_text(SCENARIO_FILES[name])
        argv = [*self.command(name, duration, default_duration), "--force"]  # a fresh run replaces the old one
        print(f"testbed {' '.join(argv)}", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "testbed", *argv], capture_output=True, text=True)
        self.wall_s += time.perf_counter() - t0
        if proc.returncode != 0:
            raise RuntimeError(f"testbed {' '.join(argv)} exited {proc.returncode}: {proc.stderr.strip()}")
        s = json.loads(json_path.read_text())
        if s["status"] != "completed":
            raise RuntimeError(f"{name}: run {s['status']}")
        self.summaries[key] = s
        return s

    def recording(self, name: str, duration: float, default_duration: float = 5000.0):
        from testbed.recording import read_recording

        self.run(name, duration, default_duration)
        return read_recording(self.path(name, duration, default_duration))

    def testbed_json(self, argv: list[str]):
        """The JSON a ``testbed`` command prints on stdout."""
        print(f"testbed {' '.join(argv)}", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "testbed", *argv], capture_output=True, text=True)
        self.wall_s += time.perf_counter() - t0
        if proc.returncode not in (0, 1):  # crosscheck exits 1 when a target is missed: still report it
            raise RuntimeError(f"testbed {' '.join(argv)} exited {proc.returncode}: {proc.stderr.strip()}")
        return json.loads(proc.stdout)


def table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def g3(x) -> str:
    """Three significant digits, trailing zeros kept (0.0170); an en dash for a missing value."""
    return "–" if x is None else "0" if x == 0 else f"{x:#.3g}"


def e2(x) -> str:
    """Two significant digits in exponent form without padding: 2.3e-2."""
    if x is None:
        return "–"
    if x == 0:
        return "0"
    mantissa, exponent = f"{x:.1e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def sci3(x) -> str:
    """Three significant digits, exponent form outside [1e-3, 1e3): 172, 2.93e5, 2.34e-28."""
    if x is None:
        return "–"
    if x == 0 or 1e-3 <= abs(x) < 1e3:
        return f"{x:.3g}"
    return exp3(x)


def exp3(x) -> str:
    """Three significant digits in exponent form without padding: 3.79e-3."""
    if x is None:
        return "–"
    mantissa, exponent = f"{x:.2e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def degs(values, fmt: str = ".1f") -> str:
    return ", ".join(f"{a:{fmt}}" for a in values)


def value_at(t_s: np.ndarray, values: np.ndarray, t: float) -> float:
    """The sample of a recorded series at time ``t`` [s] (the nearest one)."""
    return float(np.ravel(values[np.argmin(np.abs(t_s - t))])[0])


def window_max(t_s: np.ndarray, norms: np.ndarray, a: float, b: float) -> float:
    """The largest value of ``norms`` over a <= t <= b."""
    inside = (t_s >= a - 1e-9) & (t_s <= b + 1e-9)
    return float(norms[inside].max())


def windows(duration: float, edges: tuple) -> list[tuple[float, float]]:
    return [(a, min(b, duration)) for a, b in edges if a < duration]


def header_line(runner: Runner, names, duration: float, what: str = "") -> str:
    first = names[0]
    cmd = "python -m testbed " + " ".join(runner.command(first, duration))
    others = f" (and the same for {', '.join(names[1:])})" if len(names) > 1 else ""
    return f"{what}Seed {runner.seed}, {duration:g} s, MuJoCo truth; `{cmd}`{others}."


def summary_table(r: Runner, D: float) -> str:
    rows = []
    for name in PAPER_RUNS:
        s = r.run(name, D)
        rows.append([f"{name} ({s['estimator']}, {s['planner']})", f"{s['param_error_norm']:.3f}",
                     degs(s["axis_error_deg"]), g3(s["max_excitation_norm"]), g3(s["max_bus_rate"]),
                     f"{s['max_wheel_rate']:.0f}", e2(s["momentum_error_norm"]),
                     "–" if s["trace_P"] is None else f"{s['trace_P']:.3f}",
                     "–" if s["max_sigma"] is None else f"{s['max_sigma']:.3f}"])
    sigma_t, sigma = r.recording("paper-case3", D).scalars["estimate/max_sigma"]
    sigma = sigma[:, 0]
    steps = np.diff(sigma)
    note = (f"\n\npaper-case3: max 1σ of P {sigma[0]:.3f} at t = {sigma_t[0]:g} s → {sigma[-1]:.3f} at "
            f"{sigma_t[-1]:g} s; largest increase between samples {e2(max(steps.max(), 0.0))} "
            f"({'non-increasing' if steps.max() <= 0 else 'not monotone'}).")
    return header_line(r, PAPER_RUNS, D) + "\n\n" + table(
        ["scenario", "‖θ̂ − θ‖", "axis errors a₁..a₄ [deg]", "max ‖n‖ [rad/s²]", "max ‖ω‖ [rad/s]",
         "max \\|ν\\| [rad/s]", "final ‖ĥ − h‖ [N m s]", "trace P", "max 1σ"], rows) + note


def theta_error_table(r: Runner, D: float) -> str:
    times = sorted({t for t in THETA_TIMES_S if t <= D} | {D})
    rows = []
    for name in PAPER_RUNS:
        t_s, v = r.recording(name, D).scalars["estimate/theta_error_norm"]
        rows.append([LABELS[name]] + [f"{value_at(t_s, v, t):.3f}" for t in times])
    return (header_line(r, PAPER_RUNS, D, "‖θ̂ − θ‖ from the recordings (`estimate/theta_error_norm`). ")
            + "\n\n" + table(["t [s]"] + [f"{t:g}" for t in times], rows))


def h_error_table(r: Runner, D: float) -> str:
    ws = windows(D, H_WINDOWS_S)
    rows = []
    for name in PAPER_RUNS:
        t_s, h = r.recording(name, D).scalars["estimate/h_error"]
        norms = np.linalg.norm(h, axis=1)
        rows.append([LABELS[name]] + [e2(window_max(t_s, norms, a, b)) for a, b in ws])
    return (header_line(r, PAPER_RUNS, D, "Largest ‖ĥ − h‖ [N m s] in a window, from the recordings "
                        "(`estimate/h_error`, true rates in Y₁). ")
            + "\n\n" + table(["window [s]"] + [f"{a:g}–{b:g}" for a, b in ws], rows))


def identifiability(r: Runner, names, D: float) -> list[dict]:
    paths = [str(r.path(n, D, 5000.0)) for n in names]
    for n in names:
        r.run(n, D)
    return r.testbed_json(["identifiability", *paths, "--json"])


def identifiability_table(r: Runner, D: float) -> str:
    names = ("paper-fig18", "paper-case2", "paper-case3", "paper-case3-true-rates")
    analyses = identifiability(r, names, D)
    paths = " ".join(str(r.path(n, D, 5000.0)) for n in names)
    rows, details = [], []
    for name, a in zip(names, analyses):
        c = a["counts"]
        rows.append([name, ", ".join(sci3(w["g"]) for w in a["wheel_directions"]),
                     f"{c['learned']} / {c['weak']} / {c['never']}"])
        for w in a["wheel_directions"]:
            details.append([name, "(" + ", ".join(f"{x:+.2f}" for x in w["u"]) + ")", sci3(w["g"]),
                            sci3(w["g_over_floor"]), w["status"]])
    floors = ", ".join(f"{n}: kσ² = {sci3(a['noise_floor'])}" for n, a in zip(names, analyses))
    head = (f"Seed {r.seed}, {D:g} s, MuJoCo truth; the runs of "
            f"`python -m testbed run NAME --seed {r.seed} --duration {D:g} --json --out DIR/NAME.rrd`, then "
            f"`python -m testbed identifiability {paths} --json`.")
    out = head + "\n\n" + table(["run", "Gram eigenvalues g [rad²/s²]", "combinations learned / weak / never"], rows)
    out += f"\n\nWheel-space directions (eigenvectors of the Gram, noise floor {floors} rad²/s²):\n\n"
    out += table(["run", "direction u", "g [rad²/s²]", "g / kσ²", "status"], details)
    fig18 = analyses[0]
    never = [i["rls_sigma"] for i in fig18["information"] if i["status"] == "never"]
    s18 = r.run("paper-fig18", D)
    out += (f"\n\npaper-fig18: the RLS 1σ claimed along the never-learned combinations "
            f"{min(never):.2g}–{max(never):.2g} (prior {fig18['information'][0]['prior_sigma']:.3f}); "
            f"final |â| = {degs(s18['axis_norm'], '.2f')}.")
    return out


def eiv_table(r: Runner, D: float) -> str:
    rows = []
    for name in EIV_RUNS:
        s = r.run(name, D)
        rows.append([name, f"{s['param_error_norm']:.3f}", degs(s["axis_error_deg"], ".2f"),
                     g3(s["max_excitation_norm"])])
    return header_line(r, EIV_RUNS, D) + "\n\n" + table(
        ["run", "‖θ̂ − θ‖", "axis errors [deg]", "max ‖n‖ [rad/s²]"], rows)


def unit_axes_table(r: Runner, D: float) -> str:
    rows = []
    for name in EIV_RUNS:
        s = r.run(name, D)
        rows.append([name, degs(s["axis_error_deg"], ".2f"), degs(s["axis_error_unit_deg"], ".2f")])
    return (header_line(r, EIV_RUNS, D, "Axis errors of θ̂ (`axis_error_deg`) and of the most likely unit-norm "
                        "axes (`axis_error_unit_deg`). ")
            + "\n\n" + table(["run", "θ̂ as it is [deg]", "unit-norm axes [deg]"], rows))


def unknown_h_table(r: Runner, D: float) -> str:
    times = sorted({t for t in UNKNOWN_H_TIMES_S if t <= D} | {D})
    rows = []
    for t in times:
        s = r.run("tumble-unknown-H", t)
        rows.append([f"{t:g}", exp3(s["H_N_error_norm"]), f"{s['param_error_norm']:.3f}"])
    known = r.run("tumble-known-H", D)
    unknown = r.run("tumble-unknown-H", D)
    a = identifiability(r, ("tumble-unknown-H",), D)[0]
    head = (f"Seed {r.seed}, MuJoCo truth; `python -m testbed " + " ".join(r.command("tumble-unknown-H", times[0]))
            + f"` for each duration T (a run of T seconds is the first T seconds of a longer one).")
    out = head + "\n\n" + table(["T [s]", "final ‖Ĥ_N − H_N‖ [N m s]", "‖θ̂ − θ‖"], rows)
    out += "\n\n" + header_line(r, ("tumble-unknown-H", "tumble-known-H"), D) + "\n\n" + table(
        ["run", "‖θ̂ − θ‖", "axis errors [deg]", "combinations learned / weak / never"],
        [["tumble-unknown-H (H_N estimated)", f"{unknown['param_error_norm']:.3f}",
          degs(unknown["axis_error_deg"], ".2f"),
          f"{a['counts']['learned']} / {a['counts']['weak']} / {a['counts']['never']}"],
         ["tumble-known-H (H_N given)", f"{known['param_error_norm']:.3f}", degs(known["axis_error_deg"], ".2f"), ""]])
    out += f"\n\n`tumble-known-H` is the scenario file `{r.out_dir / 'tumble-known-H.toml'}`:\n\n```toml\n"
    out += SCENARIO_FILES["tumble-known-H"] + "```"
    return out


def noise_free_table(r: Runner, D: float) -> str:
    d = min(D, NOISE_FREE_DURATION_S)
    ws = windows(d, NOISE_FREE_WINDOWS_S)
    rows = []
    for name, dur, default in (("paper-case1", D, 5000.0), ("paper-case1-noise-free", d, NOISE_FREE_DURATION_S)):
        t_s, h = r.recording(name, dur, default).scalars["estimate/h_error"]
        norms = np.linalg.norm(h, axis=1)
        rows.append([name] + [e2(window_max(t_s, norms, a, b)) for a, b in ws])
    head = (f"Seed {r.seed}, MuJoCo truth; `python -m testbed "
            + " ".join(r.command("paper-case1-noise-free", d, NOISE_FREE_DURATION_S))
            + f"` ({d:g} s) beside the paper-case1 run ({D:g} s). Largest ‖ĥ − h‖ [N m s] in a window.")
    out = head + "\n\n" + table(["run"] + [f"{a:g}–{b:g} s" for a, b in ws], rows)
    out += "\n\nThe scenario file:\n\n```toml\n" + SCENARIO_FILES["paper-case1-noise-free"] + "```"
    return out


def crosscheck_table(r: Runner, D: float) -> str:
    c = r.testbed_json(["crosscheck", "--duration", f"{D:g}", "--json"])
    keys = (("max ‖ω_mj − ω_an‖ [rad/s]", "max_omega_err"), ("max ‖ω‖ [rad/s]", "max_omega"),
            ("max \\|ν_mj − ν_an\\| [rad/s]", "max_nu_err"), ("max attitude difference [rad]", "max_attitude_err"),
            ("MuJoCo momentum drift (relative)", "momentum_drift_rel"),
            ("max drive acceleration error [rad/s²]", "max_drive_accel_err"), ("passes", "passes"))
    def fmt(k, v):
        return str(v) if isinstance(v, bool) else f"{v:.3g}" if k == "max_omega" else e2(v)

    rows = [[label] + [fmt(k, c[s][k]) for s in c] for label, k in keys]
    head = f"{D:g} s; `python -m testbed crosscheck --duration {D:g} --json`."
    return head + "\n\n" + table(["quantity"] + list(c), rows)


BUILDERS = {"summary": summary_table, "theta-error": theta_error_table, "h-error": h_error_table,
            "identifiability": identifiability_table, "errors-in-variables": eiv_table,
            "unit-axes": unit_axes_table, "unknown-H": unknown_h_table, "noise-free": noise_free_table,
            "crosscheck": crosscheck_table}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=5000.0, help="seconds per run (default 5000, the paper's)")
    p.add_argument("--seed", type=int, default=0, help="noise seed of every run (default 0)")
    p.add_argument("--only", action="append", choices=TABLES, metavar="NAME",
                   help=f"print only this table (repeatable): {', '.join(TABLES)}")
    p.add_argument("--out", type=Path, default=Path("runs/paper-results"), help="recordings and summaries")
    p.add_argument("--reuse", action="store_true", help="reuse complete runs with the same seed and duration in --out")
    args = p.parse_args(argv)
    if not np.isfinite(args.duration) or args.duration <= 0:
        p.error(f"--duration must be a positive number of seconds, got {args.duration}")
    args.out.mkdir(parents=True, exist_ok=True)
    runner = Runner(args.out, args.seed, args.reuse)
    t0 = time.perf_counter()
    for name in args.only or TABLES:
        print(f"### {name}\n\n{BUILDERS[name](runner, args.duration)}\n", flush=True)
    print(f"{len(runner.summaries)} runs; {time.perf_counter() - t0:.0f} s in all, "
          f"{runner.wall_s:.0f} s in testbed commands", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
