"""NSB tasks, LOS guidance and the path generator against hand-derived cases (thesis ch. 6)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from usvcosim.contracts.scenario_file import load_scenario
from usvcosim.services.algorithms.formation import FormationGuidance, Kinematics, default_offsets
from usvcosim.services.algorithms.nsb import (
    NullSpaceController,
    barycenter_jacobian,
    formation_jacobian,
    inter_vessel_tasks,
    pinv_full_row_rank,
)
from usvcosim.services.algorithms.path import Arc, Line, PathGenerator
from usvcosim.services.runtime.inprocess import InProcessRun

ROOT = Path(__file__).resolve().parents[2]


def test_formation_jacobian_is_6_21_and_JJt_is_half_identity():
    J = np.array(formation_jacobian(2))
    np.testing.assert_array_equal(J, 0.5 * np.array([[1, 0, -1, 0], [0, 1, 0, -1]]))
    np.testing.assert_allclose(J @ J.T, 0.5 * np.eye(2))  # (6.22)
    assert np.linalg.matrix_rank(np.array(formation_jacobian(4))) == 6  # full row rank for N = 4 too


def test_formation_and_barycenter_tasks_are_orthogonal():
    for n in (2, 3, 5):
        J_f, J_b = formation_jacobian(n), barycenter_jacobian(n)
        np.testing.assert_allclose(np.array(J_f) @ np.array(pinv_full_row_rank(J_b)), 0.0, atol=1e-15)  # (6.50)
        np.testing.assert_allclose(np.array(J_b) @ np.array(pinv_full_row_rank(J_f)), 0.0, atol=1e-15)
        # the plain-float pseudo-inverse is numpy's, to rounding
        np.testing.assert_allclose(pinv_full_row_rank(J_f), np.linalg.pinv(np.array(J_f)), atol=1e-14)


def test_null_space_projection_removes_the_conflicting_component():
    nsb = NullSpaceController(default_offsets(2, 20.0), (0.01, 0.1), 20.0, 0.1)
    rng = np.random.default_rng(0)
    for _ in range(20):
        v = rng.normal(size=4)
        J_f, N_f = np.array(nsb.J_f), np.array(nsb.N_f)
        np.testing.assert_allclose(J_f @ (N_f @ v), 0.0, atol=1e-12)
        # what survives the projection is pure barycenter motion: both vessels move alike
        w = N_f @ v
        np.testing.assert_allclose(w[:2], w[2:], atol=1e-12)


def test_highest_priority_task_is_met_exactly_when_vessels_are_too_close():
    nsb = NullSpaceController(default_offsets(2, 20.0), (0.01, 0.1), 20.0, 0.1)
    p = np.array([0.0, -5.0, 0.0, 5.0])  # 10 m apart, d_o = 20 m
    out = nsb.step(p, 0.0, np.array([5.0, 0.0]))
    assert out.collision_active
    J_o, e_o = inter_vessel_tasks(p, 20.0)
    # perfect tracking of v_d fulfils task 1 whatever the lower tasks ask: J_o v_d = Lambda_o (d_o - sigma)
    np.testing.assert_allclose(np.array(J_o) @ np.array(out.velocity), 0.1 * np.array(e_o), atol=1e-12)
    assert out.velocity[1] < 0 < out.velocity[3]  # they move apart across the path
    far = nsb.step(np.array([0.0, -20.0, 0.0, 20.0]), 0.0, np.array([5.0, 0.0]))
    assert not far.collision_active
    np.testing.assert_allclose(far.velocity, [5.0, 0.0, 5.0, 0.0], atol=1e-12)  # in formation: v_b only


def test_formation_task_corrects_in_the_path_frame():
    """Odin 2 m too far to port on a north-east path: the correction is across the path with gain
    Lambda_f^p[1] = 0.1 (6.18-6.19), opposite for Frigg, nothing along the path."""
    nsb = NullSpaceController(default_offsets(2, 20.0), (0.01, 0.1), 20.0, 0.1)
    g = math.pi / 4
    right = np.array([-math.sin(g), math.cos(g)])
    p = np.r_[-22.0 * right, 20.0 * right]
    v, err = (np.array(x) for x in nsb.formation_task(p, g))
    # sigma_f = 1/2 (p1 - p2) = -21 right; desired -20 right -> error +1 across (in the path frame)
    np.testing.assert_allclose(err, [0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(v[:2], 0.1 * right, atol=1e-12)  # J_f^+ = 2 J_f^T: v_1 = R Lambda e
    np.testing.assert_allclose(v[2:], -v[:2], atol=1e-12)


def make_guidance(waypoints, **kw):
    args = dict(speed_mps=5.0, offsets=default_offsets(2, 20.0), gains_path_frame=(0.01, 0.1),
                inter_vessel_min_m=20.0, inter_vessel_gain=0.1, lookahead_mu=10000.0, k_theta=1.0,
                inscribed_radius_m=125.0, circle_frequency=0.01, step_s=0.1)
    args.update(kw)
    return FormationGuidance(waypoints, **args)


def test_los_course_uses_the_lookahead_of_6_34():
    g = make_guidance([(0.0, 0.0), (1000.0, 0.0)])
    # barycenter 100 m east (to the right) of a northbound path: Delta = sqrt(1e4 + 1e4)
    vessels = [Kinematics(0.0, 80.0, 0.0, 5.0, 0.0), Kinematics(0.0, 120.0, 0.0, 5.0, 0.0)]
    _, tel = g.step(0.0, vessels)
    assert tel.cross_track_error_m == pytest.approx(100.0)
    assert tel.los_course_rad == pytest.approx(-math.atan(100.0 / math.sqrt(20000.0)))  # (6.33)


def test_surge_is_reduced_ahead_of_large_turns_6_11a():
    g = make_guidance([(0.0, 0.0), (0.0, 1000.0)])  # path due east, vessels heading north
    vessels = [Kinematics(0.0, -20.0, 0.0, 5.0, 0.0), Kinematics(0.0, 20.0, 0.0, 5.0, 0.0)]
    refs, _ = g.step(0.0, vessels)
    for r in refs:
        assert r.surge_mps == pytest.approx(r.speed_mps * (1 + math.cos(r.course_rad - 0.0)) / 2)
        assert r.surge_mps < 0.75 * r.speed_mps


def test_the_crab_angle_of_6_11b_is_the_thesis_s_unless_u_d_falls_below_half_the_surge():
    """psi_d = chi - atan(v / u_d) (6.11b) while u_d >= u / 2 (a course error up to ~90 deg, 6.11a);
    beyond it u_d -> 0 and atan(v / u_d) -> 90 deg: the denominator is held at u / 2."""
    g = make_guidance([(0.0, 0.0), (2500.0, 2500.0 * math.sqrt(3))])  # path at 60 deg, vessels heading north
    across = (-math.sin(math.pi / 3), math.cos(math.pi / 3))  # in formation across the path, +-d_f
    vessels = [Kinematics(20.0 * across[0], -20.0 * across[1], 0.0, 5.0, 0.4),
               Kinematics(-20.0 * across[0], 20.0 * across[1], 0.0, 5.0, -0.4)]
    refs, _ = g.step(0.0, vessels)  # course errors well below 90 deg
    for r, v in zip(refs, vessels, strict=True):
        assert r.surge_mps > v.surge_mps / 2
        assert r.heading_rad == pytest.approx(r.course_rad - math.atan(v.sway_mps / r.surge_mps), abs=1e-12)
    g = make_guidance([(0.0, 0.0), (-5000.0, 0.0)])  # path due south, vessels heading north: reversed
    refs, _ = g.step(0.0, vessels)
    for r, v in zip(refs, vessels, strict=True):
        assert r.surge_mps < v.surge_mps / 2
        expected = math.remainder(r.course_rad - math.atan(v.sway_mps / (v.surge_mps / 2)), 2 * math.pi)
        assert r.heading_rad == pytest.approx(expected, abs=1e-12)


def test_a_formation_started_facing_away_from_its_route_turns_round_and_follows_it(tmp_path):
    """Both vessels start at 5 m/s heading 225 deg, the reverse of the first leg. u_d (6.11a) is ~0,
    and the crab angle over u_d (6.11b) put the heading reference up to 90 deg off, its gain from sway
    unbounded: the formation sailed away for good (629 m off the route after 300 s, no waypoint). Now
    it turns round within a turning circle and the route's errors settle as from a good start."""
    from usvcosim.services.results.timeseries import read_timeseries

    sc = load_scenario(ROOT / "scenarios" / "formation-route.toml", [
        "simulation.duration_s=300", "vessels[0].heading_deg=225", "vessels[1].heading_deg=225"])
    run = InProcessRun(sc, "r", tmp_path)
    try:
        run.run(sc.simulation.steps)
    finally:
        run.finish()
    d = read_timeseries(tmp_path / "timeseries.csv")
    radius = sc.trajectory.inscribed_radius_m
    assert np.max(np.abs(d["cross_track_error_m"])) < radius  # turned round inside a turning circle
    assert d["waypoints_reached"][-1] >= 1
    late = d["t_s"] > 150.0
    assert np.max(np.abs(d["cross_track_error_m"][late])) < sc.formation.cross_track_offset_m
    assert np.max(np.abs(d["formation_cross_m"][late] - 2 * sc.formation.cross_track_offset_m)) < 10.0


def test_theta_update_cancels_the_along_track_term_6_31():
    """On a line (kappa = 0), with the update law (6.29) the along-track error obeys
    x_dot = -k_theta x / sqrt(1 + x^2), whatever the vessels' speed along the path."""
    g = make_guidance([(0.0, 0.0), (5000.0, 0.0)], k_theta=0.5)
    h = 0.1
    vessels = [Kinematics(30.0, -20.0, 0.0, 4.0, 0.0), Kinematics(30.0, 20.0, 0.0, 4.0, 0.0)]
    _, tel0 = g.step(0.0, vessels)
    x0 = tel0.along_track_error_m
    moved = [Kinematics(v.north_m + 4.0 * h, v.east_m, 0.0, 4.0, 0.0) for v in vessels]
    _, tel1 = g.step(h, moved)
    x_dot = (tel1.along_track_error_m - x0) / h
    assert x_dot == pytest.approx(-0.5 * x0 / math.sqrt(1 + x0 * x0), rel=1e-9)


def test_waypoint_switching_by_along_track_distance_despite_a_cross_track_error():
    """(6.55): a barycenter 80 m beside the leg still switches, where a circle of acceptance of
    R_c would never have been entered."""
    path = PathGenerator([(0.0, 0.0), (500.0, 0.0), (500.0, 500.0)], radius=125.0, frequency=0.01)
    for k in range(1000):
        bary = (path.sample().point[0], 80.0)
        path.advance(5.0, 0.1, k * 0.1, bary)
        if path.reached == [0, 1]:
            break
    assert path.reached == [0, 1] and isinstance(path.segment, Arc)
    # the turn starts R_c tan(45 deg) = 125 m before the waypoint
    assert path.segment.entrance[0] == pytest.approx(375.0, abs=1.0)  # one 0.5 m step of resolution


def test_inscribed_circle_is_continuous_and_ends_on_the_new_course():
    path = PathGenerator([(0.0, 0.0), (500.0, 0.0), (500.0, 500.0), (1000.0, 500.0)], 125.0, 0.01)
    last_point, last_angle = path.sample().point, path.sample().angle
    kinds, reached_order = [], []
    for k in range(6000):
        s = path.sample()
        step = math.hypot(s.point[0] - last_point[0], s.point[1] - last_point[1])
        assert step < 0.6  # 5 m/s * 0.1 s, plus the k_theta term: no jumps in the path point
        assert abs(math.remainder(s.angle - last_angle, 2 * math.pi)) < math.radians(1.0)  # <= epsilon_c (6.60)
        last_point, last_angle = s.point, s.angle
        kinds.append(s.kind)
        path.advance(5.0, 0.1, k * 0.1, s.point)  # barycenter on the path
        reached_order = list(path.reached)
        if path.finished:
            break
    assert path.finished and reached_order == [0, 1, 2, 3]
    assert "arc" in kinds and kinds[-1] == "line"
    assert path.segment.angle == pytest.approx(0.0, abs=math.radians(1.0))  # last leg due north


@pytest.mark.parametrize("radius, h", [(125.0, 0.1), (40.0, 0.1), (15.0, 0.1), (125.0, 0.9), (60.0, 1.0),
                                       (10.0, 0.5)])
def test_an_arc_ends_on_its_course_however_far_a_step_turns(radius, h):
    """(6.60) ends an arc when its tangent is within epsilon_c = 0.5 deg of the target angle. A step
    turns the tangent by U h / R_c (2.3 deg at R_c = 15 m, h = 0.1 s; 4.3 deg at 125 m and 0.9 s):
    more than the 1 deg window jumped over it, and the formation sailed whole extra circles (the
    four-leg route with R_c = 15 m turned 900 deg instead of 180). Oracle: the route's geometry, its
    turns add up to the legs' course changes, each passed by at most one step's turn."""
    waypoints = [(0.0, 0.0), (600.0, 600.0), (600.0, 1300.0), (1300.0, 1300.0), (1700.0, 900.0)]
    legs = [math.atan2(b[1] - a[1], b[0] - a[0]) for a, b in zip(waypoints, waypoints[1:], strict=False)]
    route_turn = sum(abs(math.remainder(b - a, 2 * math.pi)) for a, b in zip(legs, legs[1:], strict=False))
    per_step = 5.0 * h / radius
    path = PathGenerator(waypoints, radius, 0.01)
    turned, last = 0.0, path.sample().angle
    for k in range(int(5000 / (5.0 * h))):  # 5 km of sailing for a 2.9 km route
        path.advance(5.0, h, k * h, path.sample().point)  # the barycenter on the path at 5 m/s
        angle = path.sample().angle
        turned += abs(math.remainder(angle - last, 2 * math.pi))
        last = angle
        if path.finished:
            break
    assert path.finished and path.reached == [0, 1, 2, 3, 4]
    assert turned <= route_turn + 2 * 3 * (per_step + math.radians(0.5))  # 3 turns: into each, back out
    assert path.segment.angle == pytest.approx(legs[-1], abs=per_step + math.radians(0.5))


def test_a_lawnmower_route_with_lanes_closer_than_two_turning_radii_is_sailed_to_its_end():
    """The sweep pattern of mine countermeasures: 800 m lanes 150 m apart, R_c = 125 m. The turn onto a
    short cross leg aimed at a waypoint inside its own turning circle, which no tangent of the circle
    points at: the formation went round that circle for ever (3 of 5 waypoints in 1,000 s)."""
    waypoints = [(0.0, 0.0), (800.0, 800.0), (906.0, 694.0), (106.0, -106.0), (212.0, -212.0), (1012.0, 588.0)]
    length = sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(waypoints, waypoints[1:], strict=False))
    path = PathGenerator(waypoints, 125.0, 0.01)
    for k in range(int(2 * length / 0.5)):  # twice the route's length at 0.5 m a step
        path.advance(5.0, 0.1, k * 0.1, path.sample().point)  # the barycenter on the path
        if path.finished:
            break
    assert path.finished and path.reached == [0, 1, 2, 3, 4, 5]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(30.0, 600.0), st.floats(-math.pi, math.pi)), min_size=1, max_size=5),
       st.sampled_from([15.0, 60.0, 125.0, 250.0]))
def test_every_route_is_sailed_to_its_last_waypoint(legs, radius):
    """Any route (legs of 30-600 m, any turn, R_c from 15 to 250 m: short legs, sharp and reversing
    turns, waypoints inside the turning circles): with the barycenter on the path, every waypoint is
    reached in order within twice the route's length plus a circle per turn. Oracle: the route itself."""
    waypoints, heading = [(0.0, 0.0)], 0.0
    for length, turn in legs:
        heading += turn
        n, e = waypoints[-1]
        waypoints.append((n + length * math.cos(heading), e + length * math.sin(heading)))
    budget = 2 * sum(length for length, _ in legs) + 2 * math.pi * radius * len(legs)
    path = PathGenerator(waypoints, radius, 0.01)
    for k in range(int(budget / 0.5)):
        path.advance(5.0, 0.1, k * 0.1, path.sample().point)
        if path.finished:
            break
    assert path.finished and path.reached == list(range(len(waypoints)))


def test_an_avoidance_turn_stepped_past_its_angle_ends_there_not_in_a_turn_back():
    """A step that turns past COLAV's avoidance angle ends the entry circle on that course (before:
    a turn back the other way started, or, past the window, the arc went on round)."""
    path = PathGenerator([(0.0, 0.0), (3000.0, 0.0)], 15.0, 0.01)
    path.avoid(math.radians(60), "continue", (0.0, 0.0))
    for _ in range(200):
        path.advance(5.0, 0.1, 0.0, path.sample().point)
        assert isinstance(path.segment, Line) or path.segment.direction > 0  # no turn back
        if isinstance(path.segment, Line):
            break
    assert isinstance(path.segment, Line) and path.segment.angle == pytest.approx(math.radians(60), abs=0.01)


def test_arc_geometry_6_58_6_59():
    arc = Arc((0.0, 0.0), 0.0, +1.0, 100.0, 0.01)  # heading north, turning starboard
    assert arc.centre == pytest.approx((0.0, 100.0))
    assert arc.point(0.0) == pytest.approx((0.0, 0.0), abs=1e-12)
    quarter = math.pi / 2 / 0.01
    assert arc.point(quarter) == pytest.approx((100.0, 100.0), abs=1e-9)
    assert arc.tangent_angle(quarter) == pytest.approx(math.pi / 2)
    assert arc.speed() == pytest.approx(1.0)


def test_avoidance_hooks_suggestions_1_and_2():
    path = PathGenerator([(0.0, 0.0), (2000.0, 0.0), (2000.0, 1000.0)], 125.0, 0.01)
    for k in range(200):
        path.advance(5.0, 0.1, k * 0.1, path.sample().point)
    here = path.sample().point
    path.avoid(math.radians(30), "continue", here)  # suggestion 2: through an inscribed circle
    assert isinstance(path.segment, Arc) and path.segment.entrance == pytest.approx(here)
    for _ in range(2000):
        path.advance(5.0, 0.1, 0.0, path.sample().point)
        if isinstance(path.segment, Line):
            break
    assert isinstance(path.segment, Line) and path.segment.angle == pytest.approx(math.radians(30), abs=0.01)
    assert path.segment.target is None
    path.resume("continue", path.sample().point)  # back towards waypoint 1 through a circle
    assert isinstance(path.segment, Arc) and path.segment.direction < 0
    bary = (100.0, 40.0)
    path.avoid(math.radians(-20), "restart", bary)  # suggestion 1 (6.56): a line from the barycenter
    assert isinstance(path.segment, Line) and path.segment.origin == bary and path.theta == 0.0
    path.resume("restart", (300.0, 50.0))
    assert path.segment.origin == (0.0, 0.0) and path.theta == pytest.approx(300.0)


def test_a_waypoint_the_avoidance_carried_the_formation_past_counts_as_reached():
    """(6.55) on the route's own legs while avoiding: past the switching point of waypoint 1 along its
    leg, the route resumes towards waypoint 2; before, it turned back to waypoint 1, and one an obstacle
    lay on was circled for ever (avoid, resume towards it, avoid again)."""
    path = PathGenerator([(0.0, 0.0), (600.0, 0.0), (600.0, 700.0), (1300.0, 700.0)], 125.0, 0.01)
    path.avoid(math.radians(-45), "continue", (300.0, 0.0))
    path.advance(5.0, 0.1, 60.0, (450.0, -100.0))  # 150 m to go along the leg: more than R_c tan(45 deg)
    assert path.next_waypoint == 1 and path.reached == [0]
    path.advance(5.0, 0.1, 70.0, (500.0, -150.0))  # 100 m to go: within 125 m, the turn point is passed
    assert path.next_waypoint == 2 and path.reached == [0, 1] and path.reached_at_s == [0.0, 70.0]
    path.resume("continue", (500.0, -150.0))
    assert path._turn_target == 2  # towards waypoint 2, not back to 1
    # the last waypoint passed while avoiding: resumed, the route goes on along the last leg
    path.avoid(math.radians(60), "continue", (600.0, 600.0))
    path.advance(5.0, 0.1, 80.0, (1350.0, 800.0))  # beyond waypoint 2's turn and past the last one
    assert path.finished and path.reached == [0, 1, 2, 3]
    path.resume("continue", (1350.0, 800.0))
    for _ in range(3000):
        path.advance(5.0, 0.1, 90.0, path.sample().point)
        if isinstance(path.segment, Line):
            break
    assert isinstance(path.segment, Line) and path.segment.angle == pytest.approx(0.0, abs=0.01)  # due north


def test_an_avoidance_angle_moved_back_behind_the_turn_is_reached_the_short_way():
    """COLAV re-targets while the entry circle turns (6.60). When the new angle lies behind the turn
    (the arc has turned past it), the path turns back to it on a circle the other way; before, the
    arc went on round the whole circle until its tangent met the angle again (a loop of the formation
    found in a three-target encounter)."""
    path = PathGenerator([(0.0, 0.0), (3000.0, 0.0)], 125.0, 0.01)
    path.avoid(math.radians(60), "continue", (0.0, 0.0))
    assert isinstance(path.segment, Arc) and path.segment.direction > 0
    while path.sample().angle < math.radians(40):
        path.advance(5.0, 0.1, 0.0, path.sample().point)
    path.avoidance_angle = math.radians(10)  # the controller's update while the arc still turns
    tangents = []
    for _ in range(3000):
        path.advance(5.0, 0.1, 0.0, path.sample().point)
        tangents.append(path.sample().angle)
        if isinstance(path.segment, Line):
            break
    assert isinstance(path.segment, Line) and path.segment.angle == pytest.approx(math.radians(10), abs=0.01)
    assert max(tangents) < math.radians(40) + 0.05  # never further round than it was


def _run(tmp_path: Path, overrides: list[str]) -> bytes:
    sc = load_scenario(ROOT / "scenarios" / "formation-route.toml", overrides)
    run = InProcessRun(sc, "r", tmp_path)
    try:
        run.run(sc.simulation.steps)
    finally:
        run.finish()
    return (tmp_path / "timeseries.csv").read_bytes()


def test_per_vessel_and_central_placement_compute_the_same_run_without_link_delay(tmp_path):
    """With every state fresh (lockstep, no radio delay) the two per-vessel NSB instances and the
    central one compute the same references: the recorded run is byte-identical."""
    per = _run(tmp_path / "per", ["simulation.duration_s=250", 'formation.placement="per-vessel"'])
    central = _run(tmp_path / "central", ["simulation.duration_s=250", 'formation.placement="central"'])
    assert per == central


def test_rotation_feedforward_keeps_the_formation_through_turns(tmp_path):
    from usvcosim.services.results.timeseries import read_timeseries

    def spread(flag: str, sub: str) -> float:
        _run(tmp_path / sub, ["simulation.duration_s=400", f"formation.rotation_feedforward={flag}"])
        d = read_timeseries(tmp_path / sub / "timeseries.csv")["inter_vessel_distance_m"]
        return float(np.max(np.abs(d - 40.0)))

    assert spread("true", "ff") < 2.0
    assert spread("false", "thesis") > 5.0  # the thesis's sigma_dot_d = 0 lets the formation shear


def _unshared(monkeypatch) -> None:
    from usvcosim.services.controller.core import ControllerCore

    monkeypatch.setattr(ControllerCore, "share", lambda self, earlier, direct: None)


@pytest.mark.parametrize("overrides, shared", [
    ([], True),
    (["links.radio.delay_s=0.5"], False),  # each controller reads the other's state late: its own guidance
])
def test_per_vessel_controllers_in_one_process_share_one_guidance_only_when_handed_the_same_messages(
        tmp_path, monkeypatch, overrides, shared):
    """In-process, the two per-vessel NSB instances of the default scenario (traffic and COLAV too)
    compute the same references from the same messages: stepped once a step for both, with the bits of
    two guidances stepped apart. Behind a radio link they read different states and stay apart."""
    sc = load_scenario(ROOT / "scenarios" / "default.toml", ["simulation.duration_s=120", *overrides])
    run = InProcessRun(sc, "r", tmp_path / "shared")
    controllers = [c for c in run.cores if c.kind == "controller"]
    assert [c.instance for c in controllers] == ["controller@odin", "controller@frigg"]
    stepped = []
    for g in {id(c.guidance.guidance): c.guidance.guidance for c in controllers}.values():
        g.step = (lambda step: lambda *a: stepped.append(1) or step(*a))(g.step)
    try:
        run.run(sc.simulation.steps)
    finally:
        run.finish()
    assert (controllers[0].guidance is controllers[1].guidance) is shared
    assert len(stepped) == sc.simulation.steps * (1 if shared else 2)
    _unshared(monkeypatch)
    apart = InProcessRun(sc, "r", tmp_path / "apart")
    try:
        apart.run(sc.simulation.steps)
    finally:
        apart.finish()
    assert (tmp_path / "shared" / "timeseries.csv").read_bytes() == (tmp_path / "apart" / "timeseries.csv").read_bytes()


def test_a_shared_guidance_handed_other_messages_at_the_same_step_refuses(tmp_path):
    sc = load_scenario(ROOT / "scenarios" / "formation-route.toml", ['formation.placement="per-vessel"'])
    run = InProcessRun(sc, "r", tmp_path)
    try:
        step = next(c for c in run.cores if c.kind == "controller").guidance
        assert step.shared
        states = [c.initial_outputs()[0][1] for c in run.cores if c.kind == "plant"]
        step(0, 0.0, states, None)
        assert step(0, 0.0, list(states), None) is step(0, 0.0, states, None)  # the same messages: its result
        with pytest.raises(RuntimeError, match="step 0: the controllers sharing a formation guidance"):
            step(0, 0.0, [s.model_copy() for s in states], None)
    finally:
        run.finish()
