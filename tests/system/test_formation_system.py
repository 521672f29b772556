"""Formation guidance over the real multi-process runtime, per-vessel and central placement."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from usvcosim.services.results.timeseries import read_timeseries

ROOT = Path(__file__).resolve().parents[2]


def run(scenario: str, out: Path, *extra: str) -> tuple[dict, dict[str, np.ndarray]]:
    proc = subprocess.run([sys.executable, "-m", "usvcosim", "run", str(ROOT / "scenarios" / scenario),
                           "--out", str(out), "--quiet", *extra], capture_output=True, text=True, timeout=300,
                          cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    return json.loads((out / "summary.json").read_text()), read_timeseries(out / "timeseries.csv")


@pytest.fixture(scope="module")
def routes(tmp_path_factory):
    """The four-leg route, distributed, once per placement."""
    out = {}
    for placement in ("per-vessel", "central"):
        folder = tmp_path_factory.mktemp(f"route-{placement}")
        s, d = run("formation-route.toml", folder, "--set", f'formation.placement="{placement}"')
        out[placement] = (folder, s, d)
    return out


def test_thesis_8_1_ideal_route_is_followed_exactly(tmp_path):
    s, d = run("thesis-8.1-ideal.toml", tmp_path, "--no-plots", "--set", 'formation.placement="per-vessel"')
    assert s["completed"]
    assert set(s["services"]) == {"plant@odin", "plant@frigg", "controller@odin", "controller@frigg", "recorder"}
    assert s["path"]["max_cross_track_error_m"] < 0.05 and s["path"]["waypoints_reached"] == 1
    assert abs(s["formation"]["min_inter_vessel_distance_m"] - 40.0) < 0.1
    assert abs(s["formation"]["max_inter_vessel_distance_m"] - 40.0) < 0.1
    bary_end = (d["barycenter_north_m"][-1], d["barycenter_east_m"][-1])
    assert math.hypot(bary_end[0] - bary_end[1], 0) < 0.5  # still on the north-east diagonal, past it
    assert bary_end[0] > 1500.0


@pytest.mark.parametrize("placement", ["per-vessel", "central"])
def test_route_is_followed_in_formation(routes, placement):
    out, s, d = routes[placement]
    expected = {"per-vessel": {"controller@odin", "controller@frigg"}, "central": {"controller"}}[placement]
    assert expected <= set(s["services"])
    assert s["path"]["waypoints_reached"] == s["path"]["waypoints_total"] == 4
    # waypoints reached in order, each once
    wp = d["waypoints_reached"]
    assert np.all(np.diff(wp) >= 0) and sorted(set(wp.astype(int))) == [0, 1, 2, 3, 4]
    # errors converge to zero on the straight segments: at the end of every leg and of the run
    switch_steps = np.nonzero(np.diff(wp))[0]
    for k in switch_steps[1:]:  # the end of legs 2..4 (leg 1 starts with zero errors anyway)
        assert abs(d["cross_track_error_m"][k - 10]) < 1.0
    assert s["path"]["final_cross_track_error_m"] < 0.05
    assert s["path"]["max_cross_track_error_m"] < 20.0  # bounded in the 90-degree turns
    # the formation holds: the distance stays within a few metres of 40 m
    assert 37.0 < s["formation"]["min_inter_vessel_distance_m"] and s["formation"]["max_inter_vessel_distance_m"] < 43.0
    assert s["formation"]["final_formation_error_m"] < 1.0
    # the heading references are continuous through the turns (inscribed circles): no step of the
    # turn's size; what remains is the curvature step at the ends of an arc (< 3 deg in the set-point
    # of 6.11b, smoothed to < 0.5 deg per step by the reference model 4.15)
    for v in ("odin", "frigg"):
        steps = np.abs(np.diff(np.unwrap(d[f"{v}_heading_setpoint_rad"])))
        assert np.degrees(steps.max()) < 3.0
        assert np.degrees(np.abs(np.diff(np.unwrap(d[f"{v}_heading_ref_rad"]))).max()) < 0.5
        assert np.degrees(np.abs(d[f"{v}_yaw_rate_rps"]).max()) < 6.0
    assert (out / "plots" / "nsb.png").stat().st_size > 10_000


def test_per_vessel_and_central_distributed_runs_are_identical(routes):
    """No radio delay in lockstep: each per-vessel NSB sees the same fresh states as the central one."""
    per, central = routes["per-vessel"][0], routes["central"][0]
    assert (per / "timeseries.csv").read_bytes() == (central / "timeseries.csv").read_bytes()


def test_three_vessels_keep_line_abreast_and_distributed_equals_in_process(tmp_path):
    """N = 3 (6.12-6.21 for N vessels): Odin, Hugin, Frigg 40 m apart across the route, each with its
    own plant and controller process; the middle vessel (offset 0) rides on the barycenter."""
    s, d = run("formation-three.toml", tmp_path / "dist", "--no-plots")
    assert s["completed"]
    names = ("odin", "hugin", "frigg")
    assert set(s["services"]) == {f"{k}@{v}" for k in ("plant", "controller") for v in names} | {"recorder"}
    assert s["path"]["waypoints_reached"] == 4 and s["path"]["final_cross_track_error_m"] < 0.5
    f = s["formation"]
    assert f["desired_cross_track_separation_m"] == 80.0 and f["final_formation_error_m"] < 1.0
    assert 35.0 < f["min_inter_vessel_distance_m"] and f["max_inter_vessel_distance_m"] < 45.0
    assert f["max_formation_error_m"] < 35.0  # the 80 m wide formation through R_c = 125 m turns
    on_leg = slice(len(d["t_s"]) - 300, None)  # last 30 s on the final straight leg
    gap = np.hypot(d["hugin_north_m"][on_leg] - d["barycenter_north_m"][on_leg],
                   d["hugin_east_m"][on_leg] - d["barycenter_east_m"][on_leg])
    assert gap.max() < 1.0
    run("formation-three.toml", tmp_path / "inproc", "--no-plots", "--in-process")
    assert (tmp_path / "dist" / "timeseries.csv").read_bytes() == (tmp_path / "inproc" / "timeseries.csv").read_bytes()


def test_vessels_that_start_on_the_wrong_sides_are_warned_of_and_their_contact_is_reported(tmp_path):
    """The formation puts the vessels port to starboard in scenario order. Started the other way round,
    the formation task swaps them across the path and the hulls meet (the NSB inter-vessel task, d_o,
    cannot stop two 5 m/s hulls closing across on a 60 m turning radius): `validate` and `run` warn
    before, the summary and the run's last lines say when they touched (before: nothing did; the least
    distance, 0.2 m, was in the formation block only)."""
    swapped = ["--set", "vessels[0].north_m=-14.142135623730951", "--set", "vessels[0].east_m=14.142135623730951",
               "--set", "vessels[1].north_m=14.142135623730951", "--set", "vessels[1].east_m=-14.142135623730951",
               "--set", "simulation.duration_s=60"]
    proc = subprocess.run([sys.executable, "-m", "usvcosim", "run", str(ROOT / "scenarios" / "formation-route.toml"),
                           "--out", str(tmp_path / "swapped"), "--quiet", "--no-plots", "--in-process", *swapped],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert "they start across the first leg as frigg, odin: it will swap them" in proc.stderr
    s = json.loads((tmp_path / "swapped" / "summary.json").read_text())
    hull = 2 * 5.0  # two hull discs of colav.hull_radius_m
    assert s["formation"]["min_inter_vessel_distance_m"] <= hull
    d = read_timeseries(tmp_path / "swapped" / "timeseries.csv")
    first = d["t_s"][np.nonzero(d["inter_vessel_distance_m"] <= hull)[0][0]]
    assert s["formation"]["vessels_touched_t_s"] == pytest.approx(first)
    assert f"two of the formation's hulls touched at t = {s['formation']['vessels_touched_t_s']} s" in proc.stderr
    assert "usvcosim: completed" in proc.stderr and "run stopped" not in proc.stderr, proc.stderr
    proc = subprocess.run([sys.executable, "-m", "usvcosim", "run", str(ROOT / "scenarios" / "formation-route.toml"),
                           "--out", str(tmp_path / "ok"), "--quiet", "--no-plots", "--in-process",
                           "--set", "simulation.duration_s=60"], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0 and "warning" not in proc.stderr and "collision" not in proc.stderr, proc.stderr
    assert "usvcosim: completed" in proc.stderr and "run stopped" not in proc.stderr, proc.stderr
    assert json.loads((tmp_path / "ok" / "summary.json").read_text())["formation"]["vessels_touched_t_s"] is None


def test_a_lawnmower_sweep_pattern_is_sailed_to_its_end(tmp_path):
    """Lanes 150 m apart with R_c = 125 m (the turn circles overlap): the formation, NSB and the plant in
    the loop, reaches every waypoint in order (it circled the third turn for ever) and keeps its shape."""
    lanes = "[[0.0,0.0],[800.0,800.0],[906.0,694.0],[106.0,-106.0],[212.0,-212.0],[1012.0,588.0]]"
    s, _ = run("formation-route.toml", tmp_path / "lm", "--no-plots", "--in-process",
               "--set", f"mission.waypoints={lanes}", "--set", "simulation.duration_s=1000")
    assert s["completed"] and s["path"]["waypoints_reached"] == s["path"]["waypoints_total"] == 5
    assert s["formation"]["vessels_touched_t_s"] is None
    assert s["formation"]["min_inter_vessel_distance_m"] >= 20.0  # d_o of formation-route.toml


def test_a_route_whose_waypoint_an_obstacle_lies_on_is_sailed_past_it_to_its_end(tmp_path):
    """A rock on waypoint 1: COLAV takes the formation round it and past the waypoint's turn along its leg,
    and the route goes on from there (it resumed towards the waypoint, met the rock again and circled it
    for the whole run: 0 of 4 waypoints in 700 s)."""
    rock = 'obstacles=[{name="rock", north_m=600.0, east_m=600.0, course_deg=0.0, speed_mps=0.0, radius_m=20.0}]'
    s, _ = run("formation-route.toml", tmp_path / "rock", "--no-plots", "--in-process", "--set", rock,
               "--set", 'colav.placement="central"')
    assert s["completed"] and s["path"]["waypoints_reached"] == s["path"]["waypoints_total"] == 4
    assert not s["collision"] and s["obstacles"]["rock"]["min_clearance_m"] > 0.0
