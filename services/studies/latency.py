"""Latency studies: sweep one link's delay (with optional jitter and loss) over a scenario and
measure what it does to the mission.

    usvcosim study latency SCENARIO --link radio --delays 0,0.25,0.5,1,2 [--jitter S] [--loss P]
                           [--repeat N] [--distributed] --out DIR

Controller and COLAV run per vessel (the radio link means nothing otherwise). Runs go in parallel
processes up to the core count; each is an ordinary run folder under DIR/runs/. Writes DIR/study.csv
(one row per run) and DIR/study.png: minimum obstacle distance, formation error, path error and
whether the vessels' COLAV instances chose the same turn, against the delay.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

FIELDS = ("delay_s", "repeat", "seed", "completed", "collision", "min_obstacle_distance_m",
          "min_vessel_obstacle_distance_m", "max_formation_error_m", "max_cross_track_error_m",
          "same_turn", "turns", "link_latency_p50_ms", "link_dropped", "run_dir")


def _turns(summary: dict[str, Any]) -> dict[str, list[str]]:
    """Per COLAV instance, the turns of its encounters in order."""
    out = {}
    for name, svc in summary.get("services", {}).items():
        if name.startswith("colav"):
            out[name] = [e["turn"] for e in svc.get("encounters") or []]
    return out


def row_of(summary: dict[str, Any], delay: float, repeat: int, seed: int, link: str, run_dir: Path) -> dict:
    obstacles = summary.get("obstacles") or {}
    turns = _turns(summary)
    sequences = [tuple(t) for t in turns.values()]
    link_stats = (summary.get("links") or {}).get(link, {})
    return {
        "delay_s": delay, "repeat": repeat, "seed": seed, "completed": summary.get("completed"),
        "collision": summary.get("collision"),
        "min_obstacle_distance_m": min((o["min_distance_barycenter_m"] for o in obstacles.values()), default=None),
        "min_vessel_obstacle_distance_m": min((o["min_distance_vessel_m"] for o in obstacles.values()), default=None),
        "max_formation_error_m": (summary.get("formation") or {}).get("max_formation_error_m"),
        "max_cross_track_error_m": (summary.get("path") or {}).get("max_cross_track_error_m"),
        "same_turn": len(set(sequences)) <= 1 if sequences else None,
        "turns": json.dumps(turns, sort_keys=True),
        "link_latency_p50_ms": link_stats.get("latency_p50_ms"), "link_dropped": link_stats.get("dropped"),
        "run_dir": str(run_dir),
    }


def run_one(scenario: str, out: Path, overrides: list[str], distributed: bool) -> dict[str, Any]:
    cmd = [sys.executable, "-m", "usvcosim", "run", scenario, "--out", str(out), "--quiet", "--no-plots"]
    cmd += [] if distributed else ["--in-process"]
    for o in overrides:
        cmd += ["--set", o]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    summary_path = out / "summary.json"
    if not summary_path.exists():
        raise RuntimeError(f"run in {out} failed before writing a summary:\n{proc.stderr}")
    return json.loads(summary_path.read_text())


def latency_study(scenario: str, link: str, delays: list[float], out_dir: Path, jitter: float = 0.0,
                  loss: float = 0.0, repeat: int = 1, distributed: bool = False, seed: int = 0,
                  workers: int | None = None) -> list[dict[str, Any]]:
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = []
    for d in delays:
        for r in range(repeat):
            run_dir = out_dir / "runs" / f"delay_{d:g}_r{r}"
            overrides = [f"links.{link}.delay_s={d}", f"links.{link}.jitter_s={jitter}", f"links.{link}.loss={loss}",
                         f"simulation.seed={seed + r}", 'formation.placement="per-vessel"',
                         'colav.placement="per-vessel"']
            jobs.append((d, r, seed + r, run_dir, overrides))
    workers = workers or max(1, min(len(jobs), os.cpu_count() or 1))
    with ThreadPoolExecutor(max_workers=workers) as pool:  # each job is its own process tree
        summaries = list(pool.map(lambda j: run_one(scenario, j[3], j[4], distributed), jobs))
    rows = [row_of(s, d, r, sd, link, rd) for s, (d, r, sd, rd, _) in zip(summaries, jobs, strict=True)]
    with open(out_dir / "study.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)
    plot_study(rows, link, out_dir / "study.png")
    return rows


def plot_study(rows: list[dict[str, Any]], link: str, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    d = [r["delay_s"] for r in rows]
    panels = [("min_obstacle_distance_m", "min obstacle distance (barycenter) [m]"),
              ("max_formation_error_m", "max formation error [m]"),
              ("max_cross_track_error_m", "max cross-track error [m]")]
    for ax, (key, label) in zip(axes.flat, panels, strict=False):
        ax.plot(d, [r[key] if r[key] is not None else float("nan") for r in rows], "o")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    ax = axes[1][1]
    ax.plot(d, [1.0 if r["same_turn"] else 0.0 for r in rows], "s", color="C3")
    ax.set_ylim(-0.1, 1.1)
    ax.set_yticks([0, 1], ["different", "same"])
    ax.set_ylabel("both vessels chose the same turn")
    ax.grid(True, alpha=0.3)
    for a in axes[-1]:
        a.set_xlabel(f"{link} delay [s]")
    fig.suptitle(f"latency study: {link} link")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
