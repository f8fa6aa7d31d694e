"""Test campaigns (docs/theory.md, "Test campaigns"): a TOML manifest of units, their records
and the specification (:mod:`rbrlg.campaign.manifest`), run record by record with a cache,
serially or on a Dask cluster (:mod:`rbrlg.campaign.run`), each specified quantity decided
against its limit (:mod:`rbrlg.campaign.decisions`), and the unit and fleet reports
(:mod:`rbrlg.campaign.report`)."""

from .manifest import QUANTITIES, TEMPLATE, TESTS, Campaign, Limit, RecordEntry, Unit, parse_limit
from .run import SCHEMA, CampaignResult, record_result
from .simulation import simulate_campaign

__all__ = ["Campaign", "CampaignResult", "Limit", "RecordEntry", "Unit", "QUANTITIES", "TESTS", "TEMPLATE", "SCHEMA",
           "parse_limit", "record_result", "simulate_campaign"]
