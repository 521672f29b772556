"""COLREGs scores of a run (algorithms.colregs_scores) from its timeseries.csv: the own ship is the
formation (barycenter, mean velocity of the hulls), each obstacle a target scored against it."""

from __future__ import annotations

import numpy as np

from usvcosim.contracts.campaign import Scores
from usvcosim.contracts.scenario import Scenario
from usvcosim.services.algorithms.colregs_scores import EncounterScore, Track, score_encounter
from usvcosim.services.algorithms.stats import percentile
from usvcosim.services.results.metrics import Series, clearances
from usvcosim.services.results.timeseries import barycenter


def own_track(d: Series, scenario: Scenario) -> Track:
    """The formation as one ship: the barycenter (6.24), moving with the mean of the hulls' velocities in
    NED (3.8), so its course over ground needs no differencing."""
    vessels = [v.name for v in scenario.vessels]
    bn, be = barycenter(d, vessels)
    vn = np.mean([d[f"{v}_surge_mps"] * np.cos(d[f"{v}_heading_rad"])
                  - d[f"{v}_sway_mps"] * np.sin(d[f"{v}_heading_rad"]) for v in vessels], axis=0)
    ve = np.mean([d[f"{v}_surge_mps"] * np.sin(d[f"{v}_heading_rad"])
                  + d[f"{v}_sway_mps"] * np.cos(d[f"{v}_heading_rad"]) for v in vessels], axis=0)
    return Track(d["t_s"], bn, be, np.arctan2(ve, vn), np.hypot(vn, ve))


def target_track(d: Series, name: str) -> Track:
    return Track(d["t_s"], d[f"{name}_north_m"], d[f"{name}_east_m"], d[f"{name}_course_rad"],
                 d[f"{name}_speed_mps"])


def run_scores(d: Series, scenario: Scenario, params: Scores,
               windows: dict[str, list[tuple[float, float]]] | None = None
               ) -> dict[str, tuple[EncounterScore, float | None]]:
    """Per obstacle: its score, and the 5th percentile of its clearance while within detect range.
    `windows`: per obstacle, the intervals COLAV spent avoiding it (the summary's `ca_intervals_s`, from
    its encounter log); the manoeuvres scored for an obstacle are the ones made in them. An obstacle COLAV
    never avoided is scored on every interval COLAV avoided anything in (what it did while that obstacle
    was near, as the evaluator scores it, less the planned turns). An obstacle avoided from beyond the
    detection range is judged from where COLAV began avoiding it (`score_encounter`'s `acted_from_s`).
    None: a run without an encounter log (every change after detection counts, the evaluator's way)."""
    if not scenario.obstacles or len(d["t_s"]) == 0:
        return {}
    own = own_track(d, scenario)
    out = {}
    for name, (clearance, _) in clearances(d, scenario).items():
        target = target_track(d, name)
        own_windows = windows.get(name) if windows is not None else None
        score = score_encounter(own, target, clearance, params, windows=None if windows is None else
                                own_windows or sorted(w for ws in windows.values() for w in ws),
                                acted_from_s=own_windows[0][0] if own_windows else None)
        rng = np.hypot(target.north - own.north, target.east - own.east)
        near = clearance[rng <= params.detect_range_m]
        out[name] = (score, percentile(near, 5))
    return out
