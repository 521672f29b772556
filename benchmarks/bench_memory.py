"""Memory of a distributed run: the resident set (RSS) of every service process and of the whole run,
sampled from /proc while it runs (Linux).

Cases: the default scenario; ten vessels under autopilot (10 plants, 10 controllers, the recorder);
and, with --long, the default scenario stretched to 100,000 steps, to see whether any process grows:
each process's RSS once the run is 10 % in against its RSS at the end. The services share processes
as the scenario's `deployment.processes` says (default "auto"; --processes per-service for one each);
a process is named by the services it serves.

    python benchmarks/bench_memory.py [--long] [--processes auto|shared|per-vessel|per-service]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import tomli_w

ROOT = Path(__file__).resolve().parents[1]


def _rss_mib(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


def _name(pid: int) -> str:
    try:
        args = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return str(pid)
    words = [a.decode() for a in args if a]
    if "service" not in words:
        return "runner"
    served = words[words.index("service") + 1:]
    return "+".join(w for w in served[:next((i for i, w in enumerate(served) if w.startswith("-")), len(served))])


def sample_run(scenario: Path, extra: list[str], out: Path, every_s: float = 1.0) -> dict[str, list[float]]:
    """Run it; every `every_s`: the RSS of the runner and of each service (MiB), by instance name."""
    cmd = [sys.executable, "-m", "usvcosim", "run", str(scenario), "--out", str(out), "--quiet", "--no-plots",
           *extra]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    series: dict[str, list[float]] = {}
    while proc.poll() is None:
        pids = [proc.pid, *_children(proc.pid)]
        snap = {_name(p): _rss_mib(p) for p in pids}
        if len(snap) > 2:  # the services are up
            for name, rss in snap.items():
                if rss is not None:
                    series.setdefault(name, []).append(rss)
        time.sleep(every_s)
    if proc.returncode != 0:
        raise SystemExit(f"run failed ({proc.returncode}): {proc.stderr.read()[-2000:]}")
    return series


def ten_vessels(tmp: Path) -> Path:
    doc = tomllib.loads((ROOT / "scenarios" / "autopilot-step.toml").read_text())
    first = doc["vessels"][0]
    doc["vessels"] = [{**first, "name": f"usv{i}", "east_m": 40.0 * i} for i in range(10)]
    doc["name"] = "ten-vessels"
    path = tmp / "ten.toml"
    path.write_text(tomli_w.dumps(doc))
    return path


def report(title: str, series: dict[str, list[float]], growth: bool) -> None:
    print(f"\n{title}: {len(series)} processes")
    total_peak = 0.0
    for name, s in series.items():
        total_peak += max(s)
        line = f"  {name:40s} peak {max(s):7.1f} MiB"
        if growth and len(s) >= 20:
            early = s[len(s) // 10]
            line += f"   at 10 % {early:7.1f}   at the end {s[-1]:7.1f}   growth {s[-1] - early:+6.1f}"
        print(line)
    print(f"  whole run (sum of peaks) {total_peak:.0f} MiB")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--long", action="store_true", help="also the 100,000-step default run")
    parser.add_argument("--processes", default="auto", choices=["auto", "shared", "per-vessel", "per-service"],
                        help="deployment.processes of every run")
    args = parser.parse_args()
    placement = ["--set", f'deployment.processes="{args.processes}"']
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        report("default scenario", sample_run(ROOT / "scenarios" / "default.toml", placement, tmp / "d"), False)
        report("ten vessels, autopilot", sample_run(ten_vessels(tmp), placement, tmp / "ten"), False)
        if args.long:
            s = sample_run(ROOT / "scenarios" / "default.toml", [*placement, "--set", "simulation.duration_s=10000"],
                           tmp / "long", every_s=2.0)
            report("default scenario, 100,000 steps", s, True)


if __name__ == "__main__":
    main()
