"""The workflow layer: what the command line does, as Python calls.

Above run, recording, analysis and campaign, below the command line, which only parses,
calls these and turns their outcome into an exit code; ``examples/python_api.py`` makes the
same calls. Every function refuses bad input with a ValueError of one line in the user's
words before any work, never overwrites an output unless told to (``force``), and writes
each file atomically (:mod:`testbed.outputs`).

* :mod:`~testbed.api.runs`: a scenario with its overrides (:func:`load_scenario`), a run
  checked before it starts (:func:`plan_run`), run and recorded (:func:`run_and_record`:
  the recording and the summary JSON together, as ``testbed run`` writes them);
* :mod:`~testbed.api.crosscheck`: the engines against the twin, as tables with units and
  targets and a pass or fail (:func:`crosscheck`);
* :mod:`~testbed.api.identifiability`: what a run or a recording could learn;
* :mod:`~testbed.api.campaigns`: a campaign checked, then run on Dask (imported on its
  own: it needs PyArrow and Dask);
* :mod:`~testbed.api.recordings`: comparisons, figures, a preset's MJCF.
"""

from testbed.api.crosscheck import CrosscheckReport, crosscheck
from testbed.api.identifiability import PartialRun, identifiability, identifiability_sources
from testbed.api.recordings import compare, export_model, figures
from testbed.api.runs import RecordedRun, RunPlan, default_run_path, load_scenario, plan_run, run_and_record

__all__ = ["CrosscheckReport", "PartialRun", "RecordedRun", "RunPlan", "compare", "crosscheck", "default_run_path",
           "export_model", "figures", "identifiability", "identifiability_sources", "load_scenario", "plan_run",
           "run_and_record"]
