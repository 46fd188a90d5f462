"""The ``testbed`` property of a recording checked against the summaries' own types before use.

A recording may be damaged or forged: a valid ``.rrd`` whose property lacks the summary, holds
an empty one, a number where a table belongs, or a cross-check without ``passes``. Every
reader (``testbed info``, ``figures``, ``compare``, ``identifiability``) goes through
:func:`check_property`, which refuses such a file in one line naming what is wrong, so no
reader meets a missing key or a wrong type later.

The schemas are the summaries' own: the fields and annotations of
:class:`testbed.run.results.RunSummary` for a run (and each run of a comparison), and
:data:`testbed.run.crosscheck.SUMMARY_TYPES` for each start of a cross-check.
"""

from __future__ import annotations

import dataclasses
import math

from testbed.run.crosscheck import SUMMARY_TYPES
from testbed.run.results import RunSummary

WRITERS = {"run": "`testbed run`", "crosscheck": "`testbed crosscheck --out`", "compare": "`testbed compare`",
           "identify": "`testbed identify --out`"}
NUMBER, NUMBERS, SECTION = "number", "list of numbers", "table of numbers"


def _run_types() -> dict[str, tuple[str, bool]]:
    """``{field: (type, may be null)}`` from :class:`RunSummary`'s annotations (``X | None``: may be null)."""
    out = {}
    for f in dataclasses.fields(RunSummary):
        base, _, none = str(f.type).partition(" | ")
        out[f.name] = ({"float": NUMBER, "int": "integer", "str": "text", "list": NUMBERS, "dict": SECTION}[base], bool(none))
    return out


RUN_TYPES = _run_types()
CROSSCHECK_TYPES = {k: (NUMBER if t is float else "flag" if t is bool else "text", False)
                    for k, t in SUMMARY_TYPES.items()}


def _fits(value, kind: str, nullable: bool) -> bool:
    if value is None:
        return nullable
    if kind == NUMBER:
        return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if kind == "integer":
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == "text":
        return isinstance(value, str)
    if kind == "flag":
        return isinstance(value, bool)
    if kind == SECTION:  # named numbers, each may be null (a metric that does not apply)
        return isinstance(value, dict) and all(isinstance(k, str) and _fits(v, NUMBER, True) for k, v in value.items())
    return isinstance(value, list) and all(_fits(v, NUMBER, False) for v in value)


def _check_table(table, types: dict, what: str) -> str | None:
    """Why ``table`` does not fit ``types`` (the first reason), or None."""
    if not isinstance(table, dict):
        return f"{what} is {type(table).__name__ if table is not None else 'missing'}, not a table"
    for key, (kind, nullable) in types.items():
        if key not in table:
            return f"{what} has no {key!r}"
        if not _fits(table[key], kind, nullable):
            return f"{what}'s {key!r} is {table[key]!r}, not a {kind}"
    return None


def _check_run(summary, what: str) -> str | None:
    problem = _check_table(summary, RUN_TYPES, what)
    if problem is None:
        n = len(summary["theta_true"]) // 3
        for key in ("theta_hat", "theta_true", "axis_error_deg", "axis_norm", "gram_eig", "axis_error_unit_deg"):
            size = 3 * n if key.startswith("theta") else n
            if summary[key] is not None and (n == 0 or len(summary[key]) != size):
                return f"{what}'s {key!r} has {len(summary[key])} entries, not {size} for {n} wheels"
        if (summary["trace_P"] is None) != (summary["max_sigma"] is None):
            return f"{what} has one of 'trace_P' and 'max_sigma' without the other"
    return problem


CROSSCHECK_ERRORS = ("omega_BN_B", "nu", "attitude_rad", "momentum_drift")  # <start>/error/<q>, each start


def _entities_problem(kind, summary, scalars) -> str | None:
    """Why the series a reader takes from a recording of ``kind`` are not there, or None."""
    if kind == "crosscheck":
        missing = [f"{start}/error/{q}" for start in summary for q in CROSSCHECK_ERRORS
                   if f"{start}/error/{q}" not in scalars]
        return f"the recording has no series {missing[0]!r} for its summary" if missing else None
    if kind == "compare":
        strays = [e for e in scalars if len(e.split("/")) != 3 or e.split("/")[0] != "compare"
                  or e.split("/", 2)[2] not in summary]
        return f"the recording's series {strays[0]!r} is not compare/<quantity>/<a run of its summary>" if strays else None
    return None


def property_problem(kind, summary, command, properties: dict, scalars=()) -> str | None:
    """Why a recording's ``testbed`` property does not fit its kind's schema (or the series
    ``scalars`` its readers take are not there), or None when it does; None also for a
    recording that is not a testbed one (no property at all)."""
    if not properties:
        return None
    if not isinstance(kind, str) or kind not in WRITERS:
        return f"the recording's kind is {kind!r}, not one of {', '.join(map(repr, WRITERS))}"
    if command is not None and not isinstance(command, str):
        return f"the recording's command is {command!r}, not text"
    if kind == "run":
        problem = _check_run(summary, "the recording's summary")
        scenario = properties.get("scenario")
        if problem is None and not (isinstance(scenario, dict) and isinstance(scenario.get("name"), str)):
            problem = "the recording's scenario is missing or has no name"
        return problem
    if kind == "identify":  # the report of testbed.analysis.log_report: what ran on which log
        return _check_table(summary, {"log": ("text", False), "estimator": ("text", False)}, "the recording's summary")
    if not isinstance(summary, dict) or not summary:
        return f"the recording's summary is {'empty' if summary == {} else repr(summary)[:40]}, not a table"
    for label, table in summary.items():
        what = f"the recording's summary of {label!r}"
        problem = _check_run(table, what) if kind == "compare" else _check_table(table, CROSSCHECK_TYPES, what)
        if problem:
            return problem
    return _entities_problem(kind, summary, scalars)


def check_property(path, kind, summary, command, properties: dict, scalars=()) -> None:
    """Refuse a recording whose ``testbed`` property does not fit its schema.

    Raises
    ------
    ValueError
        One line: the file, what is wrong, and which command writes such recordings.
    """
    problem = property_problem(kind, summary, command, properties, scalars)
    if problem:
        writer = WRITERS.get(kind, "the testbed")
        raise ValueError(f"{path}: {problem}; it was not written by {writer} (record it again)")
