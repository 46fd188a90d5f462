"""Recordings whose ``testbed`` property is forged or partial are refused in one line, exit 2.

The forgeries are valid ``.rrd`` files written with the testbed's own stream (the same series
and blueprint as a real run, cross-check or comparison) around a summary that was mutated:
a key dropped, a value replaced by another JSON value, the whole summary replaced, the kind
changed. A mutation that still fits the schema is a summary the readers can use; any other
must be refused by ``testbed info``, ``figures`` and ``compare`` with exit 2 and one line
that names the file, never a traceback.
"""

import copy
import json
from unittest import mock

import pytest
import rerun as rr
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from testbed import cli
from testbed.config import get_scenario
from testbed.recording import write
from testbed.recording import (describe, read_recording, write_compare_recording, write_crosscheck_recording,
                               write_run_recording)
from testbed.recording.schema import property_problem
from testbed.recording.streams import PROPERTY
from testbed.run import run
from testbed.run.crosscheck import run_crosscheck

JSON = st.recursive(st.none() | st.booleans() | st.integers(-10, 10) | st.floats(allow_nan=False, width=32)
                    | st.text(max_size=4), lambda inner: st.lists(inner, max_size=3)
                    | st.dictionaries(st.text(max_size=4), inner, max_size=3), max_leaves=6)


@pytest.fixture(scope="module")
def originals(tmp_path_factory):
    """A real run, comparison and cross-check recording (``{kind: path}``) and how each was written."""
    tmp = tmp_path_factory.mktemp("forged")
    scn = get_scenario("paper-case3").replace(duration=5.0, plant="analytic")
    result = run(scn)
    summaries, traces = run_crosscheck(3.0)
    run_path = write_run_recording(result, scn, tmp / "run.rrd", "testbed run paper-case3")
    writers = {"run": lambda out: write_run_recording(result, scn, out, "testbed run paper-case3"),
               "compare": lambda out: write_compare_recording([run_path], out, "testbed compare"),
               "crosscheck": lambda out: write_crosscheck_recording(summaries, traces, out, "testbed crosscheck")}
    paths = {"run": run_path, "compare": writers["compare"](tmp / "cmp.rrd"),
             "crosscheck": writers["crosscheck"](tmp / "cc.rrd")}
    return paths, writers


def forge(originals, writer: str, out, **fields) -> str:
    """The recording of kind ``writer`` written again by its own writer with its ``testbed`` property's
    ``fields`` replaced (``kind``, ``command`` as given; ``summary``, ``scenario`` as JSON; None: left out)."""

    def forged_stream(application_id, name, blueprint, *, kind, summary, command, extra=None):
        values = {"kind": kind, "summary": summary, "command": command, **(extra or {}), **fields}
        rec = rr.RecordingStream(application_id, recording_id="forged")
        stream = rec.binary_stream()
        rec.send_blueprint(blueprint, make_active=True, make_default=True)
        encoded = {k if k in ("kind", "command") else f"{k}_json": v if k in ("kind", "command") else json.dumps(v)
                   for k, v in values.items() if v is not None}
        rec.send_property(PROPERTY, rr.AnyValues(**encoded))
        return rec, stream

    with mock.patch.object(write, "open_stream", forged_stream):
        return str(originals[1][writer](out))


def test_the_forger_writes_what_it_is_told(originals, tmp_path):
    out = forge(originals, "run", tmp_path / "same.rrd", command="forged")
    rec, real = read_recording(out), read_recording(originals[0]["run"])
    assert rec.command == "forged" and rec.summary == real.summary and set(rec.scalars) == set(real.scalars)


def one_line_refusal(capsys, argv, path) -> None:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"testbed: error: {path}: ") and "Traceback" not in err, err


ISSUE_CASES = [  # the forgeries a fuzz found tracebacks for, each kind
    ("run", {"summary": None}), ("run", {"summary": {}}), ("run", {"summary": "null"}), ("run", {"summary": 3}),
    ("compare", {"summary": {"a": 7}}), ("compare", {"summary": []}), ("crosscheck", {"summary": {}}),
    ("crosscheck", "no passes"), ("run", {"kind": "crosscheck"}), ("crosscheck", {"kind": "run"}),
]


@pytest.mark.parametrize("kind, change", ISSUE_CASES)
def test_forged_or_partial_summaries_are_refused_by_every_reader(originals, tmp_path, capsys, kind, change):
    if change == "no passes":
        summary = copy.deepcopy(read_recording(originals[0]["crosscheck"]).summary)
        del summary["tumble"]["passes"]
        change = {"summary": summary}
    path = forge(originals, kind, tmp_path / "forged.rrd", **change)
    one_line_refusal(capsys, ["info", path], path)
    one_line_refusal(capsys, ["figures", path, "--out", str(tmp_path / "fig")], path)
    one_line_refusal(capsys, ["compare", path, str(originals[0]["run"]), "--out", str(tmp_path / "c.rrd")], path)
    assert not (tmp_path / "fig").exists() and not (tmp_path / "c.rrd").exists()


def test_figures_of_a_run_and_a_crosscheck_together_draw_each_its_own(originals):
    from testbed.analysis.figures import build_figures

    paths = originals[0]
    built = build_figures([read_recording(paths["run"]), read_recording(paths["crosscheck"])])
    assert "cc_errors" in built and "run_param_error_norm" in built
    assert [n for n in built if n.startswith("cc_")] == ["cc_errors"]  # no run figure of the cross-check
    assert all(n.startswith("run_") for n in built if n != "cc_errors")


def mutations(summary):
    """A mutated copy of a summary table: a key dropped or a value replaced, at the top or one level down."""
    keys = sorted(summary) if isinstance(summary, dict) else []

    @st.composite
    def mutate(draw):
        s = copy.deepcopy(summary)
        target = s
        if keys and isinstance(s[keys[0]], dict) and draw(st.booleans()):  # cross-check and compare: a start or run
            target = s[draw(st.sampled_from(keys))]
        inner = sorted(target)
        key = draw(st.sampled_from(inner))
        if draw(st.booleans()):
            del target[key]
        else:
            target[key] = draw(JSON)
        return s

    return mutate() | JSON


@pytest.mark.parametrize("kind", ["run", "compare", "crosscheck"])
def test_any_forged_summary_is_used_or_refused_in_one_line(originals, tmp_path_factory, kind):
    original = read_recording(originals[0][kind])
    tmp = tmp_path_factory.mktemp(f"forged-{kind}")

    @settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(summary=mutations(original.summary), command=st.none() | st.text(max_size=3))
    def check(summary, command):
        path = forge(originals, kind, tmp / "f.rrd", summary=summary, command=command)
        problem = property_problem(kind, summary, command, {**original.properties, "summary": summary},
                                   original.scalars)
        if problem is None:
            rec = read_recording(path)
            assert rec.summary == summary
            assert describe(rec).startswith(f"{path}: {kind} recording")
        else:
            with pytest.raises(ValueError) as refused:
                read_recording(path)
            message = str(refused.value)
            assert "\n" not in message and message.startswith(f"{path}: ") and "not written by" in message

    check()
