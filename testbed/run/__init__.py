"""Runs: the identification loop with injectable parts, its typed results, and the cross-check."""

from testbed.run.loop import run
from testbed.run.results import RunResult, RunSeries, RunSummary

__all__ = ["RunResult", "RunSeries", "RunSummary", "run"]
