"""Monte-Carlo campaigns: a scenario over many seeds and a grid of parameter sweeps.

`build_plan` resolves and validates every run up front; `run_campaign` runs
the plan on an engine (`LocalEngine`: worker processes on this machine;
`DaskEngine`: a Dask distributed scheduler) into a campaign folder
(`CampaignFolder`), resuming what is already done; `agents.campaign.report`
writes ``runs.csv``, the summary table and the plots from the run folders.
"""

from .coordinator import CampaignResult, run_campaign, run_seeds
from .engines import DaskEngine, LocalEngine, execute_run
from .folder import CAMPAIGN_SCHEMA, CampaignFolder
from .plan import CampaignPlan, RunTask, SweepPoint, build_plan, parse_seeds

__all__ = ["CAMPAIGN_SCHEMA", "CampaignFolder", "CampaignPlan", "CampaignResult", "DaskEngine",
           "LocalEngine", "RunTask", "SweepPoint", "build_plan", "execute_run", "parse_seeds",
           "run_campaign", "run_seeds"]
