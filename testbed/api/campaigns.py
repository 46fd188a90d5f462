"""Campaigns as the workflow runs them: every scenario checked before a cluster starts, the
campaign directory locked, the runs on Dask (:mod:`testbed.campaign`). ``testbed campaign`` is
:func:`plan_campaign` then :func:`run_planned_campaign`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from testbed.campaign.execute import CampaignOutcome
from testbed.campaign.spec import Campaign, campaign_from_toml
from testbed.api.runs import check_scenario
from testbed.outputs import check_output_dir


@dataclass(frozen=True)
class CampaignPlan:
    """A campaign checked before it starts: the campaign, its directory, and where it runs
    (``scheduler``: an existing Dask scheduler's address, else a local cluster of ``workers``)."""

    campaign: Campaign
    out: Path
    scheduler: str | None
    workers: int | None


def plan_campaign(path: str | Path, out: str | Path | None = None, *, scheduler: str | None = None,
                  workers: int | None = None) -> CampaignPlan:
    """Read the campaign file ``path`` and refuse what its runs would refuse at their start
    (each scenario's parts, before the dispersions), a bad directory ``out`` (default
    ``runs/campaigns/<name>``) and ``workers`` given with ``scheduler``. ValueError, one line."""
    campaign = campaign_from_toml(path)
    for scn in campaign.scenarios:
        check_scenario(scn.replace(plant=campaign.plant), f"{path}: scenario {scn.name}")
    folder = check_output_dir(out or f"runs/campaigns/{campaign.name}")
    if scheduler is not None and workers is not None:
        raise ValueError("--workers sizes a local cluster; with --scheduler, start the workers where the cluster runs")
    return CampaignPlan(campaign, folder, scheduler, workers)


def run_planned_campaign(plan: CampaignPlan, progress=None, on_dashboard=None) -> CampaignOutcome:
    """Run ``plan``'s outstanding runs (a campaign re-run resumes) with its directory locked, a
    second campaign on it refused before a cluster starts. ``progress(done, total, row)`` per
    finished run; ``on_dashboard(url)`` once the Dask client has a dashboard."""
    from testbed.campaign.cluster import dask_client
    from testbed.campaign.execute import run_campaign
    from testbed.campaign.store import campaign_lock

    with campaign_lock(plan.out), dask_client(plan.scheduler, plan.workers) as client:
        if client.dashboard_link and on_dashboard is not None:
            on_dashboard(client.dashboard_link)
        return run_campaign(plan.campaign, plan.out, client, progress=progress)
