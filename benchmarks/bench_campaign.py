"""Campaign throughput on Dask: the same random-encounter campaign with 1 and with 2 LocalCluster
workers (and optionally against a running scheduler), wall time, runs per minute, the speed-up, and
that every configuration produced the same rows (same seeds, same numbers).

    python benchmarks/bench_campaign.py [--count 1000] [--seed 42] [--workers 1,2] [--scheduler ADDR] [--keep DIR]

Also prints what the encounters left: hits, clearance percentiles, critical mode, mean scores.
"""

from __future__ import annotations

import argparse
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np

from usvcosim.contracts.campaign import Campaign, Encounters
from usvcosim.services.studies.campaign import run_campaign
from usvcosim.services.studies.expand import expand
from usvcosim.services.studies.report import targets_of
from usvcosim.services.studies.store import MACHINE_COLUMNS


def numbers(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in MACHINE_COLUMNS} for r in sorted(rows, key=lambda r: r["index"])]


def per_run(rows: list[dict]) -> tuple[float, float]:
    """Mean seconds per run spent stepping (steps / steps_per_s) and outside it (the rest of the run's
    wall_time_s on its worker)."""
    ok = [r for r in rows if r.get("steps") and r.get("steps_per_s")]
    if not ok:
        return float("nan"), float("nan")
    stepping = sum(r["steps"] / r["steps_per_s"] for r in ok)
    return stepping / len(ok), (sum(r["wall_time_s"] for r in ok) - stepping) / len(ok)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=42)
    parser.add_argument("--workers", default="1,2", help="LocalCluster sizes to compare")
    parser.add_argument("--scheduler", help="also run on this scheduler (e.g. tcp://127.0.0.1:8786)")
    parser.add_argument("--keep", type=Path, help="keep the first configuration's campaign folder here (rows, "
                        "report.html, worst/ to reproduce the worst runs)")
    args = parser.parse_args()
    c = Campaign(name="bench", encounters=Encounters(count=args.count, seed=args.seed))
    runs = expand(c, Path.cwd())
    results = {}
    configs = [(f"LocalCluster x{n}", int(n), None) for n in args.workers.split(",")]
    if args.scheduler:
        configs.append((f"scheduler {args.scheduler}", None, args.scheduler))
    for i, (label, n, scheduler) in enumerate(configs):
        with tempfile.TemporaryDirectory() as tmp:
            out = args.keep if args.keep is not None and i == 0 else Path(tmp) / "out"
            r = run_campaign(c, runs, out, workers=n, scheduler=scheduler, progress=False, show=lambda msg: None,
                             overwrite=True)
        results[label] = r
        print(f"{label:28s} {len(r.rows)} runs in {r.wall_s:7.1f} s  {60 * len(r.rows) / r.wall_s:6.1f} runs/min  "
              f"({r.workers} workers, {len(r.failed)} failed)")
        stepping, outside = per_run(r.rows)
        print(f"{'':28s} per run: {stepping:.3f} s stepping, {outside:.3f} s outside it (building the run, "
              "its summary, metrics and row)")
    base = next(iter(results.values()))
    for label, r in results.items():
        same = numbers(r.rows) == numbers(base.rows)
        print(f"{label:28s} speed-up {base.wall_s / r.wall_s:4.2f}x  same rows: {same}")
    targets = targets_of(base.rows)
    clear = np.array([t["min_clearance_m"] for t in targets if t.get("min_clearance_m") is not None])
    hits = [r for r in base.rows if r.get("collision")]
    print(f"{args.count} encounters (seed {args.seed}), {len(targets)} targets: hits in {len(hits)} "
          f"({100 * len(hits) / args.count:.1f} %), clearance p01 {np.percentile(clear, 1):.1f} m, "
          f"p05 {np.percentile(clear, 5):.1f} m, median {np.median(clear):.1f} m; critical mode in "
          f"{sum(bool(r.get('critical_mode')) for r in base.rows)}; mean score "
          f"{np.nanmean([t['rule'] if t.get('rule') is not None else np.nan for t in targets]):.3f}")
    hit = Counter((t.get("drawn_role"), t.get("behaviour")) for t in targets
                  if t.get("min_clearance_m") is not None and t["min_clearance_m"] <= 0.0)
    drawn = Counter((t.get("drawn_role"), t.get("behaviour")) for t in targets)
    for (role, behaviour), n in hit.most_common():
        print(f"  hit: drawn role {role}, behaviour {behaviour}: {n} of {drawn[(role, behaviour)]} such targets")


if __name__ == "__main__":
    main()
