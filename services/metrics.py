"""Run metrics computed from timeseries.csv (the same for distributed and in-process runs)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from contracts.scenario import Scenario
from services.plots import read_timeseries


def _r(x: float) -> float:
    return round(float(x), 4)


def formation_metrics(d: dict[str, np.ndarray], scenario: Scenario) -> dict[str, Any]:
    """`path` and `formation` blocks of summary.json (thesis fig. 8.5 quantities)."""
    if scenario.mission is None or "cross_track_error_m" not in d or len(d["t_s"]) == 0:
        return {}
    cross = d["cross_track_error_m"]
    ok = np.isfinite(cross)
    if not ok.any():
        return {}
    n = len(scenario.vessels)
    wanted_cross = 2.0 * scenario.formation.cross_track_offset_m if n > 1 else 0.0
    f_err = np.hypot(d["formation_along_m"][ok], d["formation_cross_m"][ok] - wanted_cross)
    reached = int(np.nanmax(d["waypoints_reached"]))
    return {
        "path": {
            "max_cross_track_error_m": _r(np.max(np.abs(cross[ok]))),
            "final_cross_track_error_m": _r(abs(cross[ok][-1])),
            "max_along_track_error_m": _r(np.max(np.abs(d["along_track_error_m"][ok]))),
            "waypoints_reached": reached,
            "waypoints_total": len(scenario.mission.waypoints) - 1,
        },
        "formation": {
            "min_inter_vessel_distance_m": _r(np.nanmin(d["inter_vessel_distance_m"])),
            "max_inter_vessel_distance_m": _r(np.nanmax(d["inter_vessel_distance_m"])),
            "max_formation_error_m": _r(np.max(f_err)),
            "final_formation_error_m": _r(f_err[-1]),
            "desired_cross_track_separation_m": _r(wanted_cross),
        },
    }


def run_metrics(out_dir: str | Path, scenario: Scenario) -> dict[str, Any]:
    path = Path(out_dir) / "timeseries.csv"
    if not path.exists():
        return {}
    d = read_timeseries(path)
    metrics: dict[str, Any] = {}
    metrics.update(formation_metrics(d, scenario))
    return {k: v for k, v in metrics.items() if not (isinstance(v, float) and math.isnan(v))}
