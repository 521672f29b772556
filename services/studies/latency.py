"""Latency studies, a special case of a campaign: one scenario, one link's delay swept (with optional
jitter and loss), controller and COLAV per vessel (the radio link means nothing otherwise).

    usvcosim study latency SCENARIO --link radio --delays 0,0.25,0.5,1,2 [--jitter S] [--loss P]
                           [--repeat N] [--distributed] [--set KEY=VALUE ...] --out DIR

The campaign engine (services.studies.campaign) runs it on Dask and writes what every campaign writes
(runs.parquet, runs.csv, report.html, ...); this adds DIR/study.png: clearance, formation error,
path error and whether the vessels' COLAV instances chose the same turns, against the delay.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from usvcosim.contracts.campaign import Campaign, Sweep
from usvcosim.services.studies.campaign import CampaignResult, run_campaign
from usvcosim.services.studies.store import RunSpec


def latency_campaign(scenario: str | Path, link: str, delays: list[float], jitter: float = 0.0, loss: float = 0.0,
                     repeat: int = 1, distributed: bool = False, seed: int = 0,
                     overrides: Sequence[str] = ()) -> Campaign:
    """`overrides`: the user's `--set`s, applied to every run after the study's own."""
    return Campaign(
        name=f"latency-{link}", description=f"{link} delay swept over {Path(scenario).name}",
        base=str(Path(scenario).resolve()),
        set=[f"links.{link}.jitter_s={jitter}", f"links.{link}.loss={loss}", f"simulation.seed={seed}",
             'formation.placement="per-vessel"', 'colav.placement="per-vessel"', *overrides],
        sweep=[Sweep(grid={f"links.{link}.delay_s": list(delays)}, repeat=repeat)],
        mode="distributed" if distributed else "in-process")


def latency_study(c: Campaign, runs: list[RunSpec], link: str, out_dir: Path, workers: int | None = None,
                  overwrite: bool = False, progress: bool = True) -> CampaignResult:
    """Run the study's campaign (`latency_campaign`, expanded by the caller: a bad delay or `--set` is
    refused before anything starts) and draw study.png."""
    result = run_campaign(c, runs, out_dir, workers=workers, overwrite=overwrite, progress=progress)
    plot_study(result.rows, link, out_dir / "study.png")
    return result


def plot_study(rows: list[dict[str, Any]], link: str, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def col(key: str) -> list[float]:
        return [float(r[key]) if isinstance(r.get(key), int | float) else math.nan for r in rows]

    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    d = col(f"param.links.{link}.delay_s")
    panels = [("min_clearance_m", "least obstacle clearance (hulls and sweep) [m]"),
              ("max_formation_error_m", "max formation error [m]"),
              ("max_cross_track_error_m", "max cross-track error [m]")]
    for ax, (key, label) in zip(axes.flat, panels, strict=False):
        ax.plot(d, col(key), "o")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    ax = axes[1][1]
    ax.plot(d, [1.0 if r.get("same_turn") else 0.0 for r in rows], "s", color="C3")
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
