"""``rbrlg campaign init PATH`` and ``rbrlg campaign run MANIFEST --out DIR [--scheduler
ADDRESS | --workers N]``."""

from __future__ import annotations

import argparse
import os
from typing import Any

__all__ = ["add_parser", "cmd_campaign"]


def add_parser(sub: Any, common: argparse.ArgumentParser) -> None:
    """The ``campaign`` command and its subcommands, on ``sub``."""
    c = sub.add_parser("campaign", parents=[common], help="a test campaign: many units, their records, a "
                       "specification, pass/fail reports",
                       description="A campaign manifest (TOML) lists the units, each unit's records with their "
                       "test and conditions, and the specification's limits; `run` analyses every record "
                       "(cached: a second run does only what is new), decides each specified quantity and writes "
                       "campaign.json, index.html (the fleet) and one page per unit.")
    cs = c.add_subparsers(dest="campaign_command", metavar="ACTION", required=True)
    i = cs.add_parser("init", parents=[common], help="write a commented manifest template")
    i.add_argument("path", metavar="PATH", help="the manifest to write (e.g. campaign.toml)")
    i.add_argument("--force", action="store_true", help="replace an existing file")
    r = cs.add_parser("run", parents=[common], help="run a campaign and write its reports")
    r.add_argument("manifest", metavar="MANIFEST")
    r.add_argument("--out", required=True, metavar="DIR", help="output folder (reports and the record cache)")
    where = r.add_mutually_exclusive_group()
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run the records as tasks on this dask.distributed scheduler (e.g. tcp://host:8786)")
    where.add_argument("--workers", type=int, default=None, metavar="N",
                       help="start a local dask.distributed cluster of N worker processes")


def cmd_campaign(args: argparse.Namespace) -> int:
    """Run one ``campaign`` subcommand."""
    from ..cli import _print
    from .manifest import TEMPLATE, Campaign

    if args.campaign_command == "init":
        if os.path.exists(args.path) and not args.force:
            raise FileExistsError(f"{args.path}: exists (pass --force to replace it)")
        from .._files import write_atomic

        write_atomic(args.path, TEMPLATE.encode())
        _print(f"wrote {args.path}: edit the units, records and limits, then `rbrlg campaign run {args.path} "
               "--out DIR`")
        return 0
    campaign = Campaign.from_toml(args.manifest)
    quiet = getattr(args, "quiet", False)
    if args.scheduler is None and args.workers is None:
        result = campaign.run(args.out, progress=False if quiet else 2.0)
    else:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise ValueError("--scheduler and --workers need dask.distributed (pip install distributed)") from None
        if args.workers is not None:
            if args.workers < 1:
                raise ValueError(f"--workers must be >= 1, got {args.workers}")
            with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,  # type: ignore[no-untyped-call]
                              dashboard_address=None) as cluster, Client(cluster) as client:  # type: ignore[no-untyped-call]
                result = campaign.run(args.out, client=client, progress=False if quiet else 2.0)
        else:
            with Client(args.scheduler, timeout=30) as client:  # type: ignore[no-untyped-call]
                result = campaign.run(args.out, client=client, progress=False if quiet else 2.0)
    _print(str(result))
    return 0
