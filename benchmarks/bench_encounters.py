"""COLAV over the encounter space: N seeded random encounters (services/studies/encounters.py), each
run in-process, and the distribution of what they leave: hull or sweep hits, clearance percentiles,
encounters that needed critical mode, the worst ones.

    python benchmarks/bench_encounters.py [--count 1000] [--seed 42] [--workers 2] [--targets 1,3]

Every encounter is a pure function of (seed, index): the same figures on any machine.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np


def one(args: tuple[int, int, tuple[int, int]]) -> dict:
    seed, index, targets = args
    from usvcosim.services.runtime.runner import run_scenario
    from usvcosim.services.studies.encounters import EncounterSpec, draw

    enc = draw(EncounterSpec(seed=seed, targets=targets), index)
    with tempfile.TemporaryDirectory() as tmp:
        s = run_scenario(enc.scenario(), Path(tmp), in_process=True, plots=False).summary
    obs = s.obstacles or {}
    return {"index": index, "roles": [t.role for t in enc.targets], "behaviour": [t.behaviour for t in enc.targets],
            "clearance": [o.min_clearance_m for o in obs.values()],
            "critical": any(o.critical_mode for o in obs.values()),
            "collision": bool(s.collision), "parts": [c.part for c in s.collisions or []]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=42)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--targets", default="1,3", help="min,max targets per encounter")
    args = parser.parse_args()
    lo, hi = (int(x) for x in args.targets.split(","))
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(one, [(args.seed, i, (lo, hi)) for i in range(args.count)], chunksize=4))
    wall = time.perf_counter() - t0
    clearance = np.array([c for r in rows for c in r["clearance"]])
    hits = [r for r in rows if r["collision"]]
    print(f"{args.count} encounters (seed {args.seed}, {lo}-{hi} targets, {len(clearance)} targets in all) in "
          f"{wall:.0f} s with {args.workers} workers ({60 * args.count / wall:.0f} runs/min)")
    print(f"  hull or sweep hits: {len(hits)} encounters ({100 * len(hits) / args.count:.1f} %)")
    print(f"  clearance p01 {np.percentile(clearance, 1):.1f} m, p05 {np.percentile(clearance, 5):.1f} m, "
          f"median {np.median(clearance):.1f} m")
    print(f"  needed critical mode: {sum(r['critical'] for r in rows)} encounters")
    for r in sorted(rows, key=lambda r: min(r["clearance"] or [np.inf]))[:10]:
        print(f"  #{r['index']:5d} {', '.join(f'{a} ({b})' for a, b in zip(r['roles'], r['behaviour'], strict=True))}:"
              f" clearance {', '.join(f'{c:.1f}' for c in r['clearance'])} m {' '.join(r['parts'])}")


if __name__ == "__main__":
    main()
