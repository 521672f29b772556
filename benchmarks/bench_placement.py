"""The command users type, distributed: `usvcosim run SCENARIO --no-plots` with the default placement
(`deployment.processes = "auto"`, services.kinds.placement) against one process per service, interleaved
in one run.

    python benchmarks/bench_placement.py [--scenarios default,formation-route,autopilot] [--repeat 3]

Prints summary.json's timing.steps_per_s (the stepping, up to every file closed), median (min-max),
the ratio auto / per-service, which placement `auto` chose and whether every run's timeseries.csv is
the same byte for byte.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from usvcosim.contracts.scenario_file import load_scenario
from usvcosim.services.kinds import placement, process_groups

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = {"default": "default.toml", "formation-route": "formation-route.toml", "autopilot": "autopilot-step.toml"}
PLACEMENTS = {"per-service": ["--set", 'deployment.processes="per-service"'], "auto": []}


def once(path: Path, extra: list[str]) -> tuple[float, str]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        proc = subprocess.run([sys.executable, "-m", "usvcosim", "run", str(path), "--out", str(out), "--quiet",
                               "--no-plots", *extra], capture_output=True, text=True, timeout=600)
        if proc.returncode != 0:
            raise SystemExit(f"{path.name} {' '.join(extra)}: {proc.stderr.strip()}")
        summary = json.loads((out / "summary.json").read_text())
        return summary["timing"]["steps_per_s"], hashlib.sha256((out / "timeseries.csv").read_bytes()).hexdigest()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", default=",".join(SCENARIOS), help=f"comma list of {', '.join(SCENARIOS)}")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    names = [n.strip() for n in args.scenarios.split(",") if n.strip()]
    unknown = [n for n in names if n not in SCENARIOS]
    if unknown:
        parser.error(f"unknown scenario {unknown[0]!r} (one of {', '.join(SCENARIOS)})")
    rates: dict[tuple[str, str], list[float]] = {}
    digests: dict[str, set[str]] = {n: set() for n in names}
    for _ in range(args.repeat):
        for name in names:
            for how, extra in PLACEMENTS.items():
                rate, digest = once(ROOT / "scenarios" / SCENARIOS[name], extra)
                rates.setdefault((name, how), []).append(rate)
                digests[name].add(digest)
    print(f"usvcosim run SCENARIO --no-plots, {args.repeat} interleaved runs each, steps/s median (min-max)")
    for name in names:
        sc = load_scenario(ROOT / "scenarios" / SCENARIOS[name], [])
        base = statistics.median(rates[(name, "per-service")])
        cells = []
        for how in PLACEMENTS:
            v = rates[(name, how)]
            cells.append(f"{how} {statistics.median(v):7.0f} ({min(v):.0f}-{max(v):.0f})")
        ratio = statistics.median(rates[(name, "auto")]) / base
        print(f"  {name:16s} {sc.simulation.steps:6d} steps: {'  '.join(cells)}  {ratio:.2f}x; auto = "
              f"{placement(sc)}, {len(process_groups(sc))} processes; timeseries.csv "
              f"{'identical' if len(digests[name]) == 1 else 'DIFFERS'}")


if __name__ == "__main__":
    main()
