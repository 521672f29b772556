"""Where the time of the command users type goes, distributed: `usvcosim run SCENARIO --no-plots
--quiet`, from the command's start to every service up (run.json says ready), the stepping
(summary.json's wall_time_s), and what comes after (the stop, the files closed, the summary), against
the whole call; barrier resends (a step waiting for a route that was not up yet).

    python benchmarks/bench_startup.py [--scenarios default,formation-route,autopilot] [--repeat 3]
        [--set KEY=VALUE ...] [--hosts one,netns]

Prints the medians (min-max) of each scenario's runs, one after the other. `--hosts one,netns` runs each
scenario on this host and on hosts of their own (`--netns`: namespaces and a router per host; root), the
two interleaved, so the start-up cost of the hosts is their difference in `ready` and `after`.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = {"default": "default.toml", "formation-route": "formation-route.toml", "autopilot": "autopilot-step.toml"}


def once(scenario: Path, out: Path, sets: list[str], hosts: str = "one") -> dict[str, float]:
    """One call, timed from outside: its start to run.json's `ready`, the summary's figures."""
    extra = [a for s in sets for a in ("--set", s)] + (["--netns"] if hosts == "netns" else [])
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "usvcosim", "run", str(scenario), "--out", str(out), "--no-plots",
                             "--quiet", *extra], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    ready = None
    while proc.poll() is None:
        if ready is None:
            try:
                if json.loads((out / "run.json").read_text() or "{}").get("ready"):
                    ready = time.monotonic() - t0
            except (OSError, ValueError):
                pass
        time.sleep(0.005)
    whole = time.monotonic() - t0
    _, err = proc.communicate()
    if proc.returncode != 0 or ready is None:
        raise SystemExit(f"{scenario.name}: exit {proc.returncode}: {err.strip()}")
    s = json.loads((out / "summary.json").read_text())
    loop = s["wall_time_s"]
    return {"ready": ready, "loop": loop, "after": whole - ready - loop, "whole": whole,
            "steps/s": s["timing"]["steps_per_s"], "resends": s["timing"]["barrier_resends"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", default="default,formation-route,autopilot")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--hosts", default="one", help="one, netns or one,netns (interleaved)")
    args = parser.parse_args()
    names = args.scenarios.split(",")
    layouts = args.hosts.split(",")
    print(f"{'scenario':16s} {'ready s':>16s} {'stepping s':>16s} {'after s':>16s} {'whole s':>16s} "
          f"{'steps/s':>8s} {'resends':>8s}")
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            by_layout: dict[str, list[dict[str, float]]] = {h: [] for h in layouts}
            for i in range(args.repeat):
                for h in layouts:
                    by_layout[h].append(once(ROOT / "scenarios" / SCENARIOS.get(name, name),
                                             Path(tmp) / f"{name}-{h}-{i}", args.set, h))
            for h, runs in by_layout.items():
                def cell(key: str, runs: list[dict[str, float]] = runs) -> str:
                    v = [r[key] for r in runs]
                    return f"{statistics.median(v):.2f} ({min(v):.2f}-{max(v):.2f})"

                label = name if len(layouts) == 1 else f"{name}/{h}"
                print(f"{label:16s} {cell('ready'):>16s} {cell('loop'):>16s} {cell('after'):>16s} "
                      f"{cell('whole'):>16s} {statistics.median(r['steps/s'] for r in runs):8.0f} "
                      f"{sum(r['resends'] for r in runs):8.0f}")


if __name__ == "__main__":
    main()
