"""Runs: the identification loop with injectable parts, its typed results, and the cross-check."""

from testbed.run.loop import control_steps, run
from testbed.run.results import RunResult, RunSeries, RunSummary

__all__ = ["RunResult", "RunSeries", "RunSummary", "control_steps", "run"]
