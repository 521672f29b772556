"""COLAV geometry and mode logic against hand-computed cones, the exact velocity-obstacle condition,
Lemma 7.1 as a property test, and the COLREGs table (thesis ch. 5, 7)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from usvcosim.services.algorithms.angles import wrap_pi
from usvcosim.services.algorithms.caa import (
    Body,
    Cone,
    classify,
    compensate,
    cpa,
    merge_cones,
    min_distance_safety_angle,
    nearest_edge,
    turning_edge,
    vision_cone,
)
from usvcosim.services.algorithms.colav import Colav
from usvcosim.services.algorithms.colav_geometry import ColavParameters

DEG = math.pi / 180


def body(n=0.0, e=0.0, course_deg=0.0, speed=0.0, radius=0.0):
    c = course_deg * DEG
    return Body(n, e, speed * math.cos(c), speed * math.sin(c), radius)


def test_static_cone_hand_computed():
    """Obstacle 100 m due north, inflated radius 10 m: half-angle asin(0.1) + alpha_o (5.11, 7.6)."""
    cone = vision_cone(body(), body(100.0, 0.0, radius=10.0), 22.5 * DEG, 5.0)
    half = math.asin(0.1) + 22.5 * DEG
    assert cone.bearing == pytest.approx(0.0)
    assert cone.port == pytest.approx(-half) and cone.starboard == pytest.approx(half)
    assert cone.contains(0.0) and cone.contains(half - 1e-9) and not cone.contains(half + 1e-6)
    assert not cone.contains(math.pi)


def test_system_radius_inflates_the_obstacle():
    system = Body(0.0, 0.0, 5.0, 0.0, 25.0)
    cone = vision_cone(system, body(300.0, 300.0, radius=5.0), 0.0, 5.0)
    d = math.hypot(300, 300)
    assert wrap_pi(cone.starboard - cone.bearing) == pytest.approx(math.asin(30.0 / d))


@settings(max_examples=300, deadline=None)
@given(edge=st.floats(-math.pi, math.pi), course=st.floats(-math.pi, math.pi), speed=st.floats(0.1, 4.9))
def test_compensated_edge_makes_the_relative_velocity_run_along_the_edge(edge, course, speed):
    """(5.1)-(5.10) with the sign logic of (5.7): v_ca - v_o is parallel to, and along, the edge;
    |v_ca| = U_b (5.3). Independent oracle: the velocity-obstacle condition itself."""
    U = 5.0
    ob = body(course_deg=course / DEG, speed=speed)
    chi = compensate(edge, ob, U)
    rel = (U * math.cos(chi) - ob.velocity_north, U * math.sin(chi) - ob.velocity_east)
    assert rel[0] * math.sin(edge) - rel[1] * math.cos(edge) == pytest.approx(0.0, abs=1e-9)
    assert rel[0] * math.cos(edge) + rel[1] * math.sin(edge) > 0.0


def test_compensation_narrows_the_cone_of_a_receding_obstacle_and_widens_an_approaching_one():
    """Same course ahead (overtaking): the obstacle moves out of the way, the compensated edges lie
    inside the static ones; reciprocal course (head-on): outside. With the sign of (5.7) inverted the
    overtaking edges would swing the wrong way, the failure the thesis's overtaking run showed."""
    system = body(0.0, 0.0, 0.0, 5.0, 25.0)
    static = vision_cone(system, body(300.0, 0.0, radius=5.0), 22.5 * DEG, 5.0)
    ahead = vision_cone(system, body(300.0, 0.0, 0.0, 3.0, 5.0), 22.5 * DEG, 5.0)
    towards = vision_cone(system, body(300.0, 0.0, 180.0, 3.0, 5.0), 22.5 * DEG, 5.0)
    assert static.port < ahead.port < 0.0 < ahead.starboard < static.starboard
    assert towards.port < static.port < 0.0 < static.starboard < towards.starboard


def test_cpa_5_29_5_30():
    t, d = cpa(body(0, 0, 0.0, 5.0), body(100.0, 50.0, 180.0, 5.0))  # head-on, 50 m lateral offset
    assert t == pytest.approx(10.0) and d == pytest.approx(50.0)
    t, d = cpa(body(0, 0, 0.0, 5.0), body(-100.0, 0.0, 0.0, 3.0))  # opening: CPA now
    assert t == 0.0 and d == pytest.approx(100.0)


@pytest.mark.parametrize("system_course, obstacle_course, speed, role", [
    (0, 180, 3, "head-on"), (0, 175, 3, "head-on"),
    (0, 270, 3, "give-way"), (45, 315, 3, "give-way"),
    (0, 90, 3, "stand-on"), (45, 135, 3, "stand-on"),
    (0, 10, 3, "overtaking"), (0, -20, 6, "overtaken"),
    (0, 123, 0.0, "static"),
])
def test_colregs_classification_5_17_5_24(system_course, obstacle_course, speed, role):
    assert classify(body(course_deg=system_course, speed=5.0), body(course_deg=obstacle_course, speed=speed),
                    0.2) == role


def test_turning_directions_5_16_5_25():
    cone = Cone(-30 * DEG, 30 * DEG, 0.0, 300.0, 22.5 * DEG)
    assert turning_edge("head-on", cone, 0.0, 2 * DEG, 0.0) == 2
    assert turning_edge("give-way", cone, 0.0, 2 * DEG, 0.0) == 2
    assert turning_edge("stand-on", cone, 0.0, 2 * DEG, 0.0) is None
    assert turning_edge("overtaken", cone, 0.0, 2 * DEG, 0.0) is None
    assert turning_edge("overtaking", cone, 0.0, 2 * DEG, 0.0) == 1  # port preferred (5.25)
    assert turning_edge("overtaking", cone, 25 * DEG, 2 * DEG, 10 * DEG) == 2  # starboard way out is short
    # static: nearest edge, starboard within the tie band (so two vessels computing apart agree)
    assert nearest_edge(cone, -20 * DEG, 2 * DEG) == 1
    assert nearest_edge(cone, 0.0, 2 * DEG) == 2
    assert nearest_edge(cone, -0.8 * DEG, 2 * DEG) == 2  # port is 1.6 deg nearer: inside the band
    assert nearest_edge(cone, -0.8 * DEG, 0.0) == 1
    assert nearest_edge(cone, -1.5 * DEG, 2 * DEG) == 1  # 3 deg nearer: outside the band


def test_merging_overlapping_and_too_narrow_cones():
    a = Cone(-20 * DEG, 10 * DEG, 0.0, 300.0, 0.0)
    b = Cone(5 * DEG, 30 * DEG, 0.0, 300.0, 0.0)  # overlaps a
    c = Cone(31 * DEG, 40 * DEG, 0.0, 300.0, 0.0)  # 1 deg gap at 300 m = 5.2 m < a 50 m formation
    far = Cone(80 * DEG, 90 * DEG, 0.0, 300.0, 0.0)
    merged = merge_cones([a, b, c, far], 0.0, 25.0)
    assert [m.members for m in merged] == [(0, 1, 2), (3,)]
    assert merged[0].port == pytest.approx(-20 * DEG) and merged[0].starboard == pytest.approx(40 * DEG)
    wide = merge_cones([a, Cone(40 * DEG, 50 * DEG, 0.0, 300.0, 0.0)], 0.0, 25.0)  # 30 deg gap: passable
    assert len(wide) == 2
    across = merge_cones([Cone(170 * DEG, -170 * DEG, 0.0, 300.0, 0.0)], math.pi, 25.0)  # wraps at +-pi
    assert across[0].port == pytest.approx(170 * DEG) and across[0].starboard == pytest.approx(-170 * DEG)


def simulate_caa(start, obstacle_radius, alpha, steps=14000, h=0.05, speed=5.0, j=2):
    """Perfect course tracking of the CAA edge (5.10) around a static obstacle at the origin.

    700 s: near the limit circle rho* = R/cos(alpha) the error decays with the time constant
    rho*^2 sin(alpha) / (v R) (about 42 s for R = 60 m, alpha = 60 deg), after an approach of up to 400 m at
    v cos(asin(R/d) + alpha); 300 s was too short for alpha = 60 deg (CI failure, d0 = 348 m).
    """
    n, e = start
    ob = body(radius=obstacle_radius)
    dmin = math.inf
    for _ in range(steps):
        cone = vision_cone(Body(n, e, 0.0, 0.0, 0.0), ob, alpha, speed)
        chi = cone.edge(j)
        n += h * speed * math.cos(chi)
        e += h * speed * math.sin(chi)
        dmin = min(dmin, math.hypot(n, e) - obstacle_radius)
    return math.hypot(n, e) - obstacle_radius, dmin


@settings(max_examples=25, deadline=None)
@given(r_o=st.floats(5.0, 60.0), alpha_deg=st.floats(10.0, 60.0), d0=st.floats(50.0, 400.0),
       bearing=st.floats(-math.pi, math.pi), j=st.sampled_from([1, 2]))
def test_lemma_7_1_distance_converges_to_R_over_cos_alpha_minus_R(r_o, alpha_deg, d0, bearing, j):
    """Lemma 7.1: following the CAA course, d_ob converges to R_o / cos(alpha_o) - R_o and, starting
    outside that circle, never goes below it."""
    alpha = alpha_deg * DEG
    d_min = r_o / math.cos(alpha) - r_o
    start_r = r_o + max(d0, d_min + 1.0)
    final, lowest = simulate_caa((start_r * math.cos(bearing), start_r * math.sin(bearing)), r_o, alpha, j=j)
    assert final == pytest.approx(d_min, abs=0.02 * r_o + 0.3)
    assert lowest >= d_min - (0.02 * r_o + 0.3)


def test_min_distance_safety_angle_5_28_5_31():
    system = Body(0.0, 0.0, 5.0, 0.0, 25.0)
    ob = body(300.0, 0.0, radius=5.0)
    assert min_distance_safety_angle(150.0, system, ob, "cpa") == pytest.approx(math.atan(150.0 / 300.0))
    tangent = min_distance_safety_angle(150.0, system, ob, "tangent")
    assert tangent + math.asin(30.0 / 300.0) == pytest.approx(math.asin(155.0 / 300.0))
    moving = body(300.0, 100.0, 180.0, 3.0, 5.0)
    _, d_cpa = cpa(system, moving)
    assert min_distance_safety_angle(150.0, system, moving, "cpa") == pytest.approx(math.atan(150.0 / d_cpa))


def logic(**kw):
    return Colav(ColavParameters.defaults(**kw))


def run_logic(colav, system_course_deg, obstacle, steps, h=0.1, follow=True):
    """A point system at 5 m/s that follows the avoidance course instantly (or keeps its course)."""
    n, e, course = 0.0, 0.0, system_course_deg * DEG
    ob = obstacle
    decisions = []
    for k in range(steps):
        system = Body(n, e, 5.0 * math.cos(course), 5.0 * math.sin(course), 25.0)
        d = colav.step(k * h, system, system_course_deg * DEG, {"o": ob})
        decisions.append(d)
        if follow and d.avoidance_course is not None:
            course = d.avoidance_course
        elif not d.ca_mode:
            course = system_course_deg * DEG
        n += h * 5.0 * math.cos(course)
        e += h * 5.0 * math.sin(course)
        ob = Body(ob.north_m + h * ob.velocity_north, ob.east_m + h * ob.velocity_east, ob.velocity_north,
                  ob.velocity_east, ob.radius_m)
    return decisions


def test_mode_logic_enters_at_d_ca_and_leaves_after_the_cpa_hysteresis():
    colav = logic(d_ca_m=345.0)
    decisions = run_logic(colav, 0.0, body(500.0, 0.0, radius=5.0), 1500)
    first = next(i for i, d in enumerate(decisions) if d.ca_mode)
    assert first * 0.1 * 5.0 == pytest.approx(500.0 - 345.0, abs=0.6)  # entered at d <= d_ca (5.12)
    [enc] = colav.log
    assert enc.colregs == "static" and enc.turn == "starboard" and enc.t_out is not None
    # not before the CPA time measured at entry (5.29): 345 m at 5 m/s
    assert enc.t_out - enc.t_in >= 345.0 / 5.0 - 0.5
    assert not decisions[-1].ca_mode


def test_obstacle_not_on_collision_course_is_ignored():
    colav = logic()
    decisions = run_logic(colav, 0.0, body(300.0, 200.0, radius=5.0), 800, follow=False)
    assert not any(d.ca_mode for d in decisions) and colav.log == []


def test_stand_on_keeps_course_then_critical_mode_turns_the_nearest_way():
    """(5.23) keep course and speed; the obstacle does not give way, so below d_critical on collision course,
    the held course still inside the cone: critical mode (5.26), nearest edge (5.27), larger angle - within
    d_critical (rule 17(a)(ii)'s action begins beyond it, with alpha_o)."""
    colav = logic(d_ca_m=345.0, d_critical_m=195.0)
    ob = body(1000.0 / 3.0, -200.0, 90.0, 3.0, 5.0)  # from port, heading east, to meet the formation at (333, 0)
    decisions = run_logic(colav, 0.0, ob, 1200)
    stand = [d for d in decisions if d.ca_mode and not d.critical_mode]
    assert stand and all(d.colregs == "stand-on" and d.avoidance_course == pytest.approx(0.0) for d in stand)
    crit = [d for d in decisions if d.critical_mode]
    within = [d for d in crit if d.distance_m <= colav.p.d_critical_m]
    assert within and all(d.safety_angle == pytest.approx(52.5 * DEG) for d in within)
    assert all(d.safety_angle == pytest.approx(22.5 * DEG) for d in crit if d.distance_m > colav.p.d_critical_m)
    assert colav.log[0].critical_mode and colav.log[0].turn in ("port", "starboard")


@pytest.mark.parametrize(("north", "margin"), [(160.0, None), (200.0, 30.0)])
def test_a_stand_on_formation_keeps_course_for_a_vessel_that_passes_clear(north, margin):
    """Rule 17(a)(i) and (b): the stand-on formation keeps its course and speed while the vessel from port,
    within d_critical and inside the cone of alpha_o, would pass clear by the CPA: 89 m off centre to
    centre (59 m clear of the formation's 25 m circle and its own 5 m), beyond the radii and
    stand_on_margin_m (80 m); or 69 m off (38 m clear) where that margin is set to 30 m. So no critical turn.
    Encounter 80 of the seed-42 thousand turned to starboard in critical mode for a crossing vessel 93 m
    off, which then gave way by the rules, turning to starboard into the formation's new track (a hit,
    -4.9 m)."""
    colav = logic(d_ca_m=345.0, d_critical_m=195.0, **({} if margin is None else {"stand_on_margin_m": margin}))
    ob = body(north, -200.0, 90.0, 3.0, 5.0)  # d_CPA 89.2 m at 41 s, or 68.6 m at 47 s
    decisions = run_logic(colav, 0.0, ob, 1200)
    assert any(d.ca_mode and d.colregs == "stand-on" for d in decisions)
    assert not any(d.critical_mode for d in decisions)
    assert all(d.avoidance_course == pytest.approx(0.0) for d in decisions if d.ca_mode)


def test_a_stand_on_formation_acts_for_a_vessel_that_would_pass_inside_the_safe_range():
    """Rule 17(a)(ii): a give-way vessel whose course passes 38 m clear (d_CPA 68.6 m) is not taking the
    appropriate action by the safe range the score counts from (r_min, 50 m clear): the stand-on formation
    acts, in critical mode, once its watch has run (a vessel let pass 35-45 m off held the seed-42
    thousand's p05 below 50 m)."""
    colav = logic(d_ca_m=345.0, d_critical_m=195.0)
    assert colav.p.stand_on_margin_m == 50.0
    decisions = run_logic(colav, 0.0, body(200.0, -200.0, 90.0, 3.0, 5.0), 1200)
    assert any(d.ca_mode and d.colregs == "stand-on" for d in decisions)
    assert any(d.critical_mode for d in decisions)


def test_overtaken_keeps_on():
    colav = logic()
    fast = body(-320.0, 0.0, 0.0, 8.0, 5.0)  # coming up from astern, faster
    decisions = run_logic(colav, 0.0, fast, 300, follow=True)
    roles = {d.colregs for d in decisions if d.ca_mode}
    assert roles <= {"overtaken"} and all(d.avoidance_course is None for d in decisions)


def test_two_obstacles_with_a_gap_narrower_than_the_formation_are_avoided_as_one():
    """Section 5.6: a 39 m passage between two buoys is too narrow for a 50 m wide formation, so their
    cones merge and the formation goes round both instead of threading the gap."""
    colav = logic(alpha_o_rad=2 * DEG)
    system = Body(0.0, 0.0, 5.0, 0.0, 25.0)
    buoys = {"west": body(300.0, -60.0, radius=5.0), "east": body(300.0, 60.0, radius=5.0)}
    d = colav.step(0.0, system, 0.0, buoys)  # heading straight for the gap
    assert d.ca_mode and d.colregs == "static" and d.turn == "starboard"
    east_cone = vision_cone(system, buoys["east"], 2 * DEG, 5.0)
    assert d.avoidance_course == pytest.approx(east_cone.starboard)  # clears the outer edge of both
    wide = logic(alpha_o_rad=2 * DEG)
    apart = {"west": body(300.0, -150.0, radius=5.0), "east": body(300.0, 150.0, radius=5.0)}
    assert not wide.step(0.0, system, 0.0, apart).ca_mode  # a wide passage is simply driven through
