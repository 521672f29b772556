"""The thesis scenario suite (scenarios/thesis/, ch. 8.2) over the real multi-process runtime:
right COLREGs class and turn, no collision, the thesis's minimum distances, the route regained."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

D_CA, ALPHA_O = 345.0, math.pi / 8
#: (5.28): the minimum distance the method is designed to keep with alpha_o from a CA entry at d_ca,
#: delta = d_ca tan(alpha_o) = 142.9 m (for a moving obstacle, in its own frame: the compensation (5.7)
#: makes the relative motion run along the cone's edge, so the same construction holds).
DESIGN_DELTA_M = D_CA * math.tan(ALPHA_O)

# scenario: (COLREGs class, turn, critical mode, minimum barycenter distance required [m]); each
# threshold is a requirement, not a measured figure: the thesis's own ROS figures (give-way > 70,
# head-on > 90, stand-on > 80 m), the design distance (5.28) where the thesis's figure is not reachable
# by the method it states (static > 200 m, overtaking > 250 m: README, "the thesis suite"), and for
# give-way-delta the minimum distance asked for, delta = 150 m to the obstacle's edge (5.28-5.31).
SUITE = {
    "static": ("static", "starboard", False, DESIGN_DELTA_M),
    "give-way": ("give-way", "starboard", False, 70.0),
    "head-on": ("head-on", "starboard", False, 90.0),
    "overtaking": ("overtaking", "port", False, DESIGN_DELTA_M),
    "stand-on": ("stand-on", None, True, 80.0),
    "give-way-delta": ("give-way", "starboard", False, 150.0 + 5.0),
}


def run(name: str, out: Path, *extra: str) -> dict:
    scenario = ROOT / "scenarios" / "thesis" / f"{name}.toml"
    proc = subprocess.run([sys.executable, "-m", "usvcosim", "run", str(scenario), "--out", str(out), "--quiet",
                           *extra], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    return json.loads((out / "summary.json").read_text())


@pytest.mark.parametrize("name", list(SUITE))
def test_thesis_scenario(name, tmp_path, in_process_run):
    colregs, turn, critical, min_distance = SUITE[name]
    # give-way distributed, with its plots; the others in one process (the runs test_golden hashes)
    if name == "give-way":
        s = run(name, tmp_path)
    else:
        s = json.loads((in_process_run(f"thesis/{name}.toml") / "summary.json").read_text())
    assert s["completed"] and s.get("collision") is False, json.dumps(s)[:3000]
    assert s["services"]["recorder"]["steps"] == s["steps"]  # the recording is complete
    [(obstacle, o)] = s["obstacles"].items()
    assert o["colregs"] == colregs
    if turn is not None:
        assert o["turn"] == turn
    else:  # stand-on: kept course and speed until critical mode chose the nearest way out
        assert o["turn"] in ("port", "starboard")
    assert o["critical_mode"] is critical
    assert o["min_distance_barycenter_m"] >= min_distance
    assert o["min_clearance_m"] > 0.0 and s["collisions"] == []  # no hull, no sweep touched
    [(t_in, t_out)] = o["ca_intervals_s"]
    assert 0 < t_in < t_out < s["sim_time_s"]
    # the route regained afterwards
    assert s["path"]["waypoints_reached"] == 1 and s["path"]["final_cross_track_error_m"] < 1.0
    assert s["formation"]["min_inter_vessel_distance_m"] > 20.0  # d_o (6.13): the vessels never came closer
    if name == "give-way":
        for plot in (f"encounter_{obstacle}", f"distance_{obstacle}", "nsb", "trajectory"):
            assert (tmp_path / "plots" / f"{plot}.png").stat().st_size > 10_000


def test_per_vessel_colav_agrees_with_the_central_one_without_delay(tmp_path):
    central = run("give-way", tmp_path / "central", "--no-plots")
    per = run("give-way", tmp_path / "per", "--no-plots", "--set", 'colav.placement="per-vessel"')
    assert {"colav@odin", "colav@frigg"} <= set(per["services"]) and "colav" not in per["services"]
    assert (tmp_path / "central" / "timeseries.csv").read_bytes() == (tmp_path / "per" / "timeseries.csv").read_bytes()
    assert per["obstacles"] == central["obstacles"]


def test_path_update_suggestion_1_restarts_at_the_barycenter(tmp_path):
    s = run("static", tmp_path, "--no-plots", "--set", 'colav.path_update="restart"', "--in-process")
    o = s["obstacles"]["rock"]
    assert s["collision"] is False and o["turn"] == "starboard" and o["min_distance_barycenter_m"] > 100.0
    assert s["path"]["waypoints_reached"] == 1 and s["path"]["final_cross_track_error_m"] < 1.0


#: The wanted passing distance delta reached (issue 34, item 8): the barycenter passes the obstacle's centre
#: at delta + R_o (delta is kept from its edge, `min_distance_method = "tangent"`), within +-5 m, for every delta
#: the refusal lets through (tests/unit/test_colav_delta.py) in [50, 200] m (the give-way case refuses 200 m). Met
#: at d_ca, the give-way turn took nearly all the time to the closest point and delta = 150 m passed 6.2 m wide;
#: met early (rule 16, `colav.give_way_early`: its CPA t_ca_s plus the turn to its cone's edge away), it is kept.
DELTA_TOLERANCE_M = 5.0


@pytest.mark.parametrize(("name", "delta"), [
    *[("static", d) for d in (50.0, 100.0, 150.0, 200.0)],
    *[("give-way-delta", d) for d in (50.0, 100.0, 150.0)],
])
def test_the_wanted_passing_distance_is_kept_within_5_m(name, delta, tmp_path):
    from usvcosim.contracts.scenario_file import load_scenario
    from usvcosim.services.runtime.runner import run_scenario

    scenario = load_scenario(ROOT / "scenarios" / "thesis" / f"{name}.toml",
                             [f"colav.min_distance_m={delta}", "output.mcap=false"])
    s = run_scenario(scenario, tmp_path / "run", in_process=True, plots=False).summary
    assert s.completed and s.obstacles is not None
    [o] = s.obstacles.values()
    wanted = delta + scenario.obstacles[0].radius_m
    assert abs(o.min_distance_barycenter_m - wanted) <= DELTA_TOLERANCE_M, (
        f"delta {delta:g} m: passed at {o.min_distance_barycenter_m:.1f} m centre to centre, wanted {wanted:g}")
