"""What a run could and could not learn, of a run made now or of a recording
(:mod:`testbed.analysis.identifiability_report`). ``testbed identifiability`` is
:func:`identifiability_sources` then :func:`identifiability` per source.
"""

from __future__ import annotations

from dataclasses import dataclass

from testbed.analysis.identifiability_report import analyse_recording, analyse_run
from testbed.api.runs import check_scenario, load_scenario
from testbed.config import Scenario
from testbed.inputs import regular_file
from testbed.recording import Recording, read_recording
from testbed.run import run
from testbed.run.parts import Parts


class PartialRun(RuntimeError):
    """A run stopped before its end, which is not analysed; ``status`` says why
    ("interrupted", "failed: ...")."""

    def __init__(self, message: str, status: str):
        super().__init__(message)
        self.status = status


@dataclass(frozen=True)
class ScenarioSource:
    """A scenario to run for the analysis, with its parts built (run once: they keep their state)."""

    scenario: Scenario
    parts: Parts


def identifiability_sources(sources: list[str], *, mjcf: str | None = None, duration: float | None = None,
                            seed: int | None = None, plant: str | None = None) -> list[Recording | ScenarioSource]:
    """Each source read or checked, all before the first run starts: a run recording (``*.rrd``)
    read, a scenario (name or ``*.toml``, with the overrides of :func:`~testbed.api.runs.load_scenario`)
    loaded and its parts built. ValueError names the source."""
    loaded = [read_recording(regular_file(s, "recording", missing_ok=True)) if s.endswith(".rrd")
              else load_scenario(s, mjcf=mjcf, duration=duration, seed=seed, plant=plant) for s in sources]
    return [ScenarioSource(s, check_scenario(s, ref)) if isinstance(s, Scenario) else s
            for ref, s in zip(sources, loaded)]


def identifiability(source: Recording | ScenarioSource, progress=None) -> dict:
    """The identifiability analysis of a recording, or of a run of a scenario made now
    (``progress(k, N)`` after each of its commands).

    Raises
    ------
    PartialRun
        The run stopped early (interrupted or failed): a partial run is not analysed.
    """
    if isinstance(source, Recording):
        return analyse_recording(source)
    scn, p = source.scenario, source.parts
    result = run(scn, p, progress=progress)
    status = result.summary.status
    if status != "completed":
        raise PartialRun(f"{scn.name}: run {status} after {result.summary.completed_s:g} s; a partial run "
                         "is not analysed", status)
    return analyse_run(result, scn)
