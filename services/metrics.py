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


def colav_metrics(d: dict[str, np.ndarray], scenario: Scenario, summary: dict[str, Any]) -> dict[str, Any]:
    """`collision` and `obstacles` blocks: distances centre to centre from the true states, COLREGs
    role / turn / critical mode / CA intervals from the (first) COLAV instance's encounter log."""
    if not scenario.obstacles or len(d["t_s"]) == 0:
        return {}
    from services.runtime.factory import colav_instances

    names = colav_instances(scenario)
    log = []
    if names:
        log = summary.get("services", {}).get(names[0], {}).get("stats", {}).get("encounters", [])
    end_t = float(d["t_s"][-1])
    hull = scenario.colav.hull_radius_m
    vessels = [v.name for v in scenario.vessels]
    collision = False
    out: dict[str, Any] = {}
    for o in scenario.obstacles:
        on, oe = d[f"{o.name}_north_m"], d[f"{o.name}_east_m"]
        per_vessel = [np.hypot(d[f"{v}_north_m"] - on, d[f"{v}_east_m"] - oe) for v in vessels]
        d_vessel = float(np.nanmin([np.nanmin(x) for x in per_vessel]))
        collision = collision or d_vessel <= hull + o.radius_m
        bn = np.mean([d[f"{v}_north_m"] for v in vessels], axis=0)
        be = np.mean([d[f"{v}_east_m"] for v in vessels], axis=0)
        mine = [e for e in log if e["obstacle"] == o.name]
        out[o.name] = {
            "min_distance_barycenter_m": _r(np.nanmin(np.hypot(bn - on, be - oe))),
            "min_distance_vessel_m": _r(d_vessel),
            "colregs": mine[0]["colregs"] if mine else None,
            "turn": mine[0]["turn"] if mine else "none",
            "critical_mode": any(e["critical_mode"] for e in mine),
            "ca_intervals_s": [[e["t_in"], e["t_out"] if e["t_out"] is not None else end_t] for e in mine],
        }
    return {"collision": bool(collision), "obstacles": out}


def _pct(values: list[float], q: float) -> float | None:
    return _r(np.percentile(values, q)) if values else None


def link_metrics(summary: dict[str, Any]) -> dict[str, Any]:
    """`links` block: per logical link, messages and drops summed over receivers, latency percentiles
    (lockstep: the age of what a step used, in simulated ms; realtime: measured delivery latency,
    with the transport's own latency before emulation as `transport_*`). The raw samples are removed
    from the per-service stats."""
    acc: dict[str, dict[str, Any]] = {}
    for svc in summary.get("services", {}).values():
        stats = svc.get("stats") or {}
        for name, st in (stats.pop("links", None) or {}).items():
            a = acc.setdefault(name, {"messages": 0, "dropped": 0, "lat": [], "tr": []})
            a["messages"] += st["messages"]
            a["dropped"] += st["dropped"]
            a["lat"] += st["latencies_ms"]
            a["tr"] += st["transport_ms"]
        if "stats" in svc and not svc["stats"]:
            del svc["stats"]
    out = {}
    for name, a in sorted(acc.items()):
        out[name] = {"messages": a["messages"], "dropped": a["dropped"],
                     "loss_ratio": _r(a["dropped"] / a["messages"]) if a["messages"] else None,
                     "latency_p50_ms": _pct(a["lat"], 50), "latency_p99_ms": _pct(a["lat"], 99),
                     "latency_max_ms": _r(max(a["lat"])) if a["lat"] else None}
        if a["tr"]:
            out[name].update(transport_p50_ms=_pct(a["tr"], 50), transport_p99_ms=_pct(a["tr"], 99))
    return {"links": out} if out else {}


def run_metrics(out_dir: str | Path, scenario: Scenario, summary: dict[str, Any] | None = None) -> dict[str, Any]:
    path = Path(out_dir) / "timeseries.csv"
    if not path.exists():
        return {}
    d = read_timeseries(path)
    metrics: dict[str, Any] = {}
    metrics.update(formation_metrics(d, scenario))
    metrics.update(colav_metrics(d, scenario, summary or {}))
    metrics.update(link_metrics(summary or {}))
    return {k: v for k, v in metrics.items() if not (isinstance(v, float) and math.isnan(v))}
