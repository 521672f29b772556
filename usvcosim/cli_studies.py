"""The `usvcosim` commands of many runs: `campaign`, `report` and `study`. Only the standard library is
imported here; each command imports what it needs when it runs (usvcosim.cli)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _campaign_error(exc: Exception) -> int:
    print(f"usvcosim: error: {exc}", file=sys.stderr)
    return 2


def _campaign_done(result, name: str) -> int:
    failed = result.failed
    print(f"usvcosim: campaign {name}: {len(result.rows)} runs ({result.ran} ran now, {result.skipped} already "
          f"done) in {result.wall_s:.1f} s, {len(failed)} failed; {result.out / 'report.html'}", file=sys.stderr)
    for r in failed[:10]:
        print(f"  failed: {r['name']}: {r.get('failed_service')}: {r.get('failure')}", file=sys.stderr)
    return 0 if not failed else 1


def cmd_campaign(args: argparse.Namespace) -> int:
    from usvcosim.contracts.errors import InputError, UserError
    from usvcosim.services.studies.campaign import run_campaign
    from usvcosim.services.studies.expand import expand, load_campaign
    from usvcosim.services.studies.folder import check_out_dir

    if args.workers is not None and args.workers < 1:  # a campaign's or a study's
        return _campaign_error(InputError("--workers: need at least 1"))
    try:
        campaign, where = load_campaign(args.campaign)
        runs = expand(campaign, where)
        out = Path(args.out) if args.out else Path("campaigns") / campaign.name
        check_out_dir(out, campaign, args.resume, args.overwrite)
    except UserError as exc:
        return _campaign_error(exc)
    try:
        result = run_campaign(campaign, runs, out, workers=args.workers, scheduler=args.scheduler,
                              resume=args.resume, overwrite=args.overwrite, progress=not args.quiet,
                              retry_failed=args.retry_failed)
    except UserError as exc:  # the scheduler cannot be reached
        return _campaign_error(exc)
    return _campaign_done(result, campaign.name)


def cmd_report(args: argparse.Namespace) -> int:
    """A campaign's report.html again, or (--compare) campaigns side by side on their common encounters."""
    from usvcosim.contracts.errors import InputError

    folders = [Path(d) for d in ([args.dir] if args.dir else []) + (args.compare or [])]
    if not folders or (args.compare and len(folders) < 2):
        return _campaign_error(InputError("report: a campaign folder, or --compare DIR1 DIR2 [...]"))
    for out in folders:
        if not (out / "campaign.json").is_file() or not (out / "runs.parquet").is_file():
            return _campaign_error(InputError(f"{out}: not a campaign folder (no campaign.json / runs.parquet)"))
    if args.compare:
        from usvcosim.services.studies.compare import write_comparison

        print(write_comparison(folders, Path(args.out)))
        return 0
    from usvcosim.services.studies.report import write_report

    print(write_report(folders[0]))
    return 0


def cmd_study(args: argparse.Namespace) -> int:
    from usvcosim.contracts.errors import InputError, UserError
    from usvcosim.contracts.scenario_file import load_scenario
    from usvcosim.services.studies.expand import expand
    from usvcosim.services.studies.folder import check_out_dir
    from usvcosim.services.studies.latency import latency_campaign, latency_study

    overrides = list(args.set or [])
    if args.workers is not None and args.workers < 1:  # a campaign's or a study's
        return _campaign_error(InputError("--workers: need at least 1"))
    try:
        load_scenario(args.scenario, overrides)
        try:
            delays = [float(x) for x in args.delays.split(",") if x.strip()]
        except ValueError:
            raise InputError(f"--delays {args.delays!r}: a comma list of delays in seconds, e.g. 0,0.25,0.5") from None
        if not delays or args.repeat < 1:
            raise InputError("--delays needs at least one delay and --repeat at least 1")
        c = latency_campaign(args.scenario, args.link, delays, args.jitter, args.loss, args.repeat, args.distributed,
                             args.seed, overrides)
        runs = expand(c, Path.cwd())  # every run's scenario: a delay, jitter or loss out of range is named here
        check_out_dir(Path(args.out), c, False, args.overwrite)
    except UserError as exc:
        return _campaign_error(exc)
    result = latency_study(c, runs, args.link, Path(args.out), workers=args.workers, overwrite=args.overwrite,
                           progress=not args.quiet)
    key = f"param.links.{args.link}.delay_s"
    for r in result.rows:
        print(f"delay {r.get(key)!s:>6} s  seed {r.get('seed')}  clearance {r.get('min_clearance_m')} m  "
              f"formation {r.get('max_formation_error_m')} m  cross-track {r.get('max_cross_track_error_m')} m  "
              f"same turn {r.get('same_turn')}")
    print(f"{Path(args.out) / 'runs.csv'}, {Path(args.out) / 'study.png'}, {Path(args.out) / 'report.html'}")
    return _campaign_done(result, c.name)
