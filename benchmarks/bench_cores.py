"""Where an in-process step goes: each core's `step` and `observe` timed over a whole run, the rest
(gates, in-process delivery) by difference, and what that makes the ceiling without the recorder
and the middleware.

    python benchmarks/bench_cores.py [SCENARIO] [--set key=value ...]
    python benchmarks/bench_cores.py --encounters 3,77,150 [--seed 42]   # campaign encounters, as a campaign runs them

With `--encounters`, the random-encounter campaign's runs of those indices (`usvcosim campaign`'s
expansion: CSV on, MCAP and plots off, in-process, the recorder inline), summed over the runs.

The timers add ~1 µs a call, so the sum is a little above an untimed run (`usvcosim run
--in-process`, summary.json's timing.steps_per_s).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import Any

from usvcosim.contracts.scenario_file import load_scenario
from usvcosim.services.runtime.inprocess import InProcessRun

ROOT = Path(__file__).resolve().parents[1]


def _timed(fn: Any, acc: Counter, name: str) -> Any:
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        t = time.perf_counter_ns()
        try:
            return fn(*args, **kwargs)
        finally:
            acc[name] += time.perf_counter_ns() - t
    return wrapper


def _scenarios(args: argparse.Namespace) -> list[tuple[str, Any]]:
    if args.encounters is None:
        return [(Path(args.scenario).name, load_scenario(args.scenario, args.set))]
    from usvcosim.contracts.campaign import Campaign, Encounters
    from usvcosim.services.studies.expand import expand

    indices = [int(i) for i in args.encounters.split(",")]
    runs = expand(Campaign(name="bench", encounters=Encounters(count=max(indices) + 1, seed=args.seed)), ROOT)
    return [(runs[i].name, runs[i].scenario()) for i in indices]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default=str(ROOT / "scenarios" / "default.toml"))
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--encounters", metavar="I,J,...", help="the random-encounter campaign's runs of these indices")
    parser.add_argument("--seed", type=int, default=42, help="the campaign's seed (with --encounters)")
    args = parser.parse_args()
    acc: Counter = Counter()
    n = total = 0
    names = []
    for name, scenario in _scenarios(args):
        names.append(name)
        with tempfile.TemporaryDirectory() as out:
            run = InProcessRun(scenario, "bench-cores", out)
            try:
                for core in run.cores:
                    core.step = _timed(core.step, acc, core.instance)  # type: ignore[method-assign]
                    core.observe = _timed(core.observe, acc, f"{core.instance} (observe)")  # type: ignore[method-assign]
                t0 = time.perf_counter_ns()
                n += run.run(scenario.simulation.steps)
                total += time.perf_counter_ns() - t0
            finally:
                run.finish()
    what = names[0] if len(names) == 1 else f"{len(names)} runs ({names[0]} ...)"
    print(f"{what}: {n} steps, {total / n / 1e3:.1f} µs a step ({n / total * 1e9:,.0f} steps/s)")
    for name, ns in acc.most_common():
        print(f"  {name:32s} {ns / n / 1e3:8.1f} µs a step")
    rest = total - sum(acc.values())
    print(f"  {'gates and delivery (the rest)':32s} {rest / n / 1e3:8.1f} µs a step")
    cores = sum(ns for name, ns in acc.items() if not name.startswith("recorder") and "(observe)" not in name)
    print(f"the cores but the recorder: {cores / n / 1e3:.1f} µs a step, a ceiling of {n / cores * 1e9:,.0f} "
          "steps/s with no recorder and no middleware")


if __name__ == "__main__":
    main()
