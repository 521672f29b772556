"""In-process runs with the observers inline against the observers in processes of their own
(services.runtime.observer_process), and inline without the recording (`output.mcap = false`, what a
campaign's runs have), interleaved in one run, with the files checked byte for byte.

    python benchmarks/bench_inprocess.py [--scenario default|autopilot|formation] [--duration S] [--repeat 3]

Prints the median steps/s (summary.json's timing.steps_per_s: the stepping, up to every file
closed) and the wall time of the whole call (the observer's interpreter starting included), with
the ratio of each to the observers inline with the recording.
"""

from __future__ import annotations

import argparse
import hashlib
import statistics
import tempfile
import time
from pathlib import Path

from usvcosim.contracts.scenario_file import load_scenario
from usvcosim.services.runtime.runner import run_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = {"autopilot": "autopilot-step.toml", "default": "default.toml", "formation": "formation-route.toml"}


def once(scenario_name: str, extra: list[str], apart: bool) -> tuple[float, float, str]:
    sc = load_scenario(ROOT / "scenarios" / SCENARIOS[scenario_name], ["output.plots=false", *extra])
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        r = run_scenario(sc, Path(tmp) / "run", in_process=True, plots=False, run_id="bench",
                         observer_processes=apart)
        total = time.perf_counter() - t0
        assert r.summary.completed
        digest = hashlib.sha256((Path(tmp) / "run" / "timeseries.csv").read_bytes()).hexdigest()
    return r.summary.timing.steps_per_s or 0.0, total, digest


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", choices=sorted(SCENARIOS), default="default")
    parser.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scenario's)")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    extra = [f"simulation.duration_s={args.duration}"] if args.duration else []
    variants = {"observers inline": (extra, False), "observers apart ": (extra, True),
                "inline, no MCAP ": ([*extra, "output.mcap=false"], False)}
    rates: dict[str, list[float]] = {v: [] for v in variants}
    totals: dict[str, list[float]] = {v: [] for v in variants}
    digests: set[str] = set()
    for _ in range(args.repeat):
        for name, (sets, apart) in variants.items():
            rate, total, digest = once(args.scenario, sets, apart)
            rates[name].append(rate)
            totals[name].append(total)
            digests.add(digest)
    steps = load_scenario(ROOT / "scenarios" / SCENARIOS[args.scenario], extra).simulation.steps
    print(f"{args.scenario}: {steps} steps, median of {args.repeat} (interleaved); timeseries.csv "
          f"{'identical' if len(digests) == 1 else 'DIFFERS'} in every run")
    base = next(iter(variants))
    for name in variants:
        r, t = statistics.median(rates[name]), statistics.median(totals[name])
        note = "" if name == base else (f"  ({r / statistics.median(rates[base]):.2f}x steps/s, "
                                        f"{t / statistics.median(totals[base]):.2f}x wall)")
        print(f"  {name}: {r:8,.0f} steps/s (range {min(rates[name]):,.0f}-{max(rates[name]):,.0f}), "
              f"{t:6.2f} s the whole call{note}")


if __name__ == "__main__":
    main()
