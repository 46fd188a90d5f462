"""Markdown documents stored in recordings: configuration, summary, provenance."""

from __future__ import annotations

import dataclasses

import numpy as np

from testbed.recording.provenance import git_revision, package_versions
from testbed.recording.streams import MOMENTUM_DISPLAY_M_PER_NMS


def run_document(result, scn, command: str) -> str:
    s = result.summary
    config = plain(dataclasses.asdict(scn))
    top = {k: v for k, v in config.items() if not isinstance(v, dict)}
    sections = [f"### {k}\n\n{table(['field', 'value'], [[f, fmt(x, exact=True)] for f, x in v.items()])}\n"
                for k, v in config.items() if isinstance(v, dict) and v]
    status = s.status if s.status == "completed" else f"**{s.status}**"
    return "\n".join([
        f"# {s.scenario}: seed {s.seed}, {s.plant} plant", "", escape(scn.description), "",
        f"Status: {status}; {s.completed_s:g} s of {s.duration_s:g} s simulated.", "",
        "## Reproduce", "", "```sh", command, "```", "", f"git revision: {git_revision()}", "",
        "## Final summary", "", table(["quantity", "value"], [[k, fmt(v)] for k, v in s.to_dict().items()
                                                           if k != "control"]), "",
        *control_lines(s.control),
        "## What the views show", "",
        "- 3D: the bus box turns with the true attitude q_BN; green arrows are the true spin axes, orange ones "
        "the estimate θ̂ (they move as it converges); blue (h) is the wheel momentum, purple (Jω) the bus "
        f"momentum, white (H) the total H_N, drawn at {MOMENTUM_DISPLAY_M_PER_NMS:g} m per N m s "
        f"(1 m = {1 / MOMENTUM_DISPLAY_M_PER_NMS:g} N m s).",
        "- Plots: parameter error, axis errors and covariance on top; wheel rates, bus rate and excitation "
        "below; error components and the momentum drift |H_N(t) − H_N(0)| at the bottom. Every plot opens on "
        "the whole run. Time is `sim_time`, simulated time, which the viewer writes in seconds, minutes and "
        "hours (\"+16m 40s\" is 1000 s).", "",
        "## Scenario configuration", "",
        table(["field", "value"], [[k, fmt(v, exact=True)] for k, v in top.items()]), "",
        *sections,
        "## Package versions", "", versions_table(),
    ])


def control_lines(control: dict | None) -> list[str]:
    """The controller's section of a run document: the run's pointing, and the payoff table
    (one row per allocation flown) where it was flown."""
    if control is None:
        return []
    own = [[k, fmt(v)] for k, v in control.items() if not k.startswith("payoff_")]
    lines = ["## Attitude control", "", table(["quantity", "value"], own), ""]
    flown = [k[len("payoff_"):].split("_", 1) for k in control if k.startswith("payoff_")]
    allocations = list(dict.fromkeys(a for a, _ in flown))
    if allocations:
        metrics = list(dict.fromkeys(m for _, m in flown))
        lines += ["### What the calibration buys (payoff slews, allocated through each set of axes)", "",
                  table(["metric", *allocations], [[m, *(fmt(control[f"payoff_{a}_{m}"]) for a in allocations)]
                                                   for m in metrics]), ""]
    return lines


def plain(x):
    """Dataclass dicts with numpy scalars turned into Python numbers (JSON- and table-ready)."""
    if isinstance(x, dict):
        return {k: plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    return x


def fmt(v, exact: bool = False) -> str:
    """A table cell: floats to 6 digits, or round-trip exact (configuration) with ``exact``."""
    if isinstance(v, float):
        return repr(v) if exact else f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return "(" + ", ".join(fmt(x, exact) for x in v) + ")"
    return escape(str(v))


def escape(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def versions_table() -> str:
    return table(["package", "version"], [[k, v] for k, v in package_versions().items()])


def crosscheck_document(summaries: dict, targets: dict, command: str) -> str:
    """The cross-check's document: summary per start, targets, provenance."""
    return "\n".join([
        "# Cross-check: MuJoCo truth vs the analytic twin", "",
        "Both plants receive the same zero-order-hold wheel command; differences are MuJoCo minus analytic.", "",
        "## Reproduce", "", "```sh", command, "```", "", f"git revision: {git_revision()}", "",
        "## Summary per start", "",
        table(["quantity", *summaries], [[k, *(fmt(s[k]) for s in summaries.values())]
                                          for k in next(iter(summaries.values()))]), "",
        "## Targets", "", table(["target", "value"], [[k, fmt(v)] for k, v in targets.items()]), "",
        "## Package versions", "", versions_table(),
    ])


def compare_document(labels: list[str], runs: list, paths: list, command: str) -> str:
    """The comparison's document: a table of the runs and the commands that made them."""
    rows = [[label, r.summary["scenario"], r.summary["plant"], r.summary["seed"], r.summary["status"],
             fmt(r.summary["param_error_norm"]), fmt(max(r.summary["axis_error_deg"])),
             fmt(r.summary["trace_P"]), f"`{p}`"] for label, r, p in zip(labels, runs, paths)]
    return "\n".join([
        "# Runs overlaid", "", "One line per run, the same colour in every plot.", "",
        table(["label", "scenario", "plant", "seed", "status", "final |θ̂ − θ|", "worst axis [deg]",
                "trace P", "file"], rows), "",
        "## Reproduce", "", "```sh", command, "```", "", "Each run:", "", "```sh",
        *(r.command for r in runs), "```",
    ])
