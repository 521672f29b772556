"""A campaign's output folder: whether it may take a campaign (`check_out_dir`, before anything runs), clearing
what a campaign wrote (`--overwrite`), the session's figures in campaign.json, each run's track file. The
files' formats are services.studies.store's."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from usvcosim.contracts.campaign import Campaign
from usvcosim.services.studies.expand import CampaignInputError, fingerprint


def check_out_dir(out: Path, c: Campaign, resume: bool, overwrite: bool) -> None:
    """Whether `out` may take this campaign; changes nothing (`--overwrite` clears it once the campaign
    has its cluster: a scheduler that cannot be reached loses nothing)."""
    from usvcosim.services.runtime.preflight import folder_problem

    if (problem := folder_problem(out)) is not None:
        raise CampaignInputError(f"--out {out}: {problem}")
    meta = out / "campaign.json"
    if meta.exists():
        if overwrite:
            return
        if not resume:
            raise CampaignInputError(f"--out {out}: holds a campaign already (--resume to continue it, "
                                     "--overwrite to start again)")
        try:
            old = json.loads(meta.read_text()).get("fingerprint")
        except (OSError, json.JSONDecodeError):
            old = None
        if old != fingerprint(c):
            raise CampaignInputError(f"--resume: {out} holds a different campaign (the file or its built-in "
                                     "changed); use another --out or --overwrite")
    elif out.exists() and any(out.iterdir()) and not overwrite:
        raise CampaignInputError(f"--out {out}: exists and is not a campaign folder; choose another")


def clear_out_dir(out: Path) -> None:
    """What a campaign wrote into `out` (--overwrite)."""
    for child in ("rows.jsonl", "specs.jsonl", "campaign.json", "runs.parquet", "runs.csv", "report.html"):
        (out / child).unlink(missing_ok=True)
    for sub in ("tracks", "worst", "failed"):
        shutil.rmtree(out / sub, ignore_errors=True)


def write_meta(out: Path, c: Campaign, total: int, ran: int, wall: float, workers: int,
                scheduler: str | None) -> None:
    meta = json.loads((out / "campaign.json").read_text())
    meta["last"] = {"runs": total, "ran": ran, "wall_s": round(wall, 2), "workers": workers,
                    "runs_per_min": round(60.0 * ran / wall, 2) if ran and wall > 0 else None,
                    "scheduler": scheduler or "LocalCluster"}
    (out / "campaign.json").write_text(json.dumps(meta, indent=2) + "\n")


def save_track(path: Path, track: dict[str, np.ndarray]) -> None:
    """A run's 1 Hz track (services.studies.rows.track_of) as tracks/NAME.npz."""
    # numpy's stub types **kwds as if a key could be `allow_pickle`
    np.savez_compressed(path, **track)  # type: ignore[arg-type]
