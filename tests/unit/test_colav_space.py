"""COLAV beyond the thesis's hand-picked geometries (the encounter space): the formation body with its
sweep, the collision-course test for obstacles faster than the formation, the way round several
cones, hysteresis both ways, critical mode for every role, the rule-following target, and the
random-encounter generator checked against an independent CPA oracle."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from usvcosim.contracts.campaign import Encounters
from usvcosim.services.algorithms.angles import wrap_pi, wrap_pi_array
from usvcosim.services.algorithms.caa import (
    Body,
    classify,
    cpa,
    leading_in,
    merge_cones,
    on_collision_course,
    sightline,
    vision_cone,
)
from usvcosim.services.algorithms.colav import Colav
from usvcosim.services.algorithms.colav_geometry import ColavParameters, free_course
from usvcosim.services.studies.encounters import ROLE_SECTORS, draw

DEG = math.pi / 180.0


def body(n, e, vn=0.0, ve=0.0, radius=5.0):
    return Body(n, e, vn, ve, radius)


@given(st.floats(200.0, 2000.0), st.floats(-math.pi, math.pi), st.floats(0.0, 4.0), st.floats(-math.pi, math.pi),
       st.floats(-math.pi, math.pi))
def test_collision_course_equals_the_compensated_cone_for_a_slower_obstacle(d, bearing, u_o, chi_o, course):
    """For an obstacle slower than the formation (Assumption 5.1), 'leads into the cone' in the obstacle's
    frame is exactly 'between the compensated edges' (5.10), away from the edges themselves."""
    system = body(0.0, 0.0, 5.0, 0.0, 25.0)
    o = body(d * math.cos(bearing), d * math.sin(bearing), u_o * math.cos(chi_o), u_o * math.sin(chi_o))
    cone = vision_cone(system, o, 22.5 * DEG, 5.0)
    if min(abs(wrap_pi(course - cone.port)), abs(wrap_pi(course - cone.starboard))) < 0.5 * DEG:
        return
    # the compensated interval of (5.10) has one solution per edge only where the obstacle cannot outrun
    # the formation along that edge; both definitions agree there
    assert on_collision_course(system, o, course, 5.0, 22.5 * DEG) == cone.contains(course)


def test_a_faster_obstacle_from_astern_is_on_collision_course_although_outside_the_compensated_interval():
    """The overtaken case with a target faster than the formation: the compensated interval points astern
    and does not hold the formation's own course, yet sailing on leads it into the target's cone."""
    system = body(0.0, 0.0, 4.5, 0.0, 25.0)
    fast = body(-180.0, 0.0, 6.4, 0.0)
    cone = vision_cone(system, fast, 22.5 * DEG, 4.5)
    assert not cone.contains(0.0)
    assert on_collision_course(system, fast, 0.0, 4.5, 22.5 * DEG)
    assert not on_collision_course(system, fast, 60 * DEG, 4.5, 22.5 * DEG)  # turning away clears it


def test_free_course_goes_round_every_cone_on_its_side():
    system = body(0.0, 0.0, 5.0, 0.0, 25.0)
    near, far = vision_cone(system, body(300.0, 0.0), 10 * DEG, 5.0), vision_cone(system, body(200.0, 120.0), 10 * DEG,
                                                                                    5.0)
    merged = merge_cones([near, far], 0.0, 25.0)
    out = free_course(0.0, 2, merged)
    assert out == pytest.approx(far.starboard)  # past both to starboard: the far one's edge
    assert free_course(0.0, 1, merged) == pytest.approx(near.port)  # port: only the near one is in the way


# --- the mode logic over time -------------------------------------------------------------------------

def logic(**kw) -> Colav:
    return Colav(ColavParameters.defaults(**kw))


def test_a_static_obstacle_found_within_d_critical_is_avoided_in_critical_mode():
    """(5.26)-(5.27): found 150 m dead ahead (below d_critical = 195 m) - the critical safety angle
    7 pi/24 and the nearest edge at once, not alpha_o."""
    colav = logic()
    system = body(0.0, 0.0, 5.0, 0.0, 25.0)
    d = colav.step(0.0, system, 0.0, {"rock": body(150.0, 0.0)})
    assert d.ca_mode and d.critical_mode and d.safety_angle == pytest.approx(7 * math.pi / 24)
    cone = vision_cone(system, body(150.0, 0.0), 7 * math.pi / 24, 5.0)
    assert d.turn == "starboard" and d.avoidance_course == pytest.approx(cone.starboard)  # a tie: starboard


def test_a_head_on_target_found_within_d_critical_is_avoided_in_critical_mode():
    colav = logic()
    d = colav.step(0.0, body(0.0, 0.0, 5.0, 0.0, 25.0), 0.0, {"ferry": body(160.0, 10.0, -3.0, 0.0)})
    assert d.ca_mode and d.critical_mode and d.colregs == "head-on" and d.safety_angle == pytest.approx(
        7 * math.pi / 24)


def test_the_held_course_is_turned_again_when_the_target_manoeuvres():
    """Not frozen after the entry turn: a give-way target that turns towards the formation puts the held
    course back into its cone, and COLAV commands a new turn (5.12 is about the obstacle, 5.29 only about
    leaving)."""
    colav = logic()
    system = body(0.0, 0.0, 5.0, 0.0, 25.0)
    crossing = body(250.0, 200.0, 0.0, -3.0)  # from starboard, westward: give way
    first = colav.step(0.0, system, 0.0, {"x": crossing}, turning=True)
    assert first.colregs == "give-way" and first.turn == "starboard"
    held = colav.step(1.0, system, 0.0, {"x": crossing}, turning=False).avoidance_course
    assert held == first.avoidance_course
    system = body(0.0, 0.0, 5.0 * math.cos(held), 5.0 * math.sin(held), 25.0)  # the formation sails it
    turned = body(250.0, 200.0, -2.6, -1.5)  # it turns south-west, towards the formation
    again = colav.step(2.0, system, 0.0, {"x": turned}, turning=False)
    assert again.ca_mode and again.avoidance_course > held + 1 * DEG
    assert not on_collision_course(system, turned, again.avoidance_course, 5.0, 22.5 * DEG - 1e-6)


def test_ca_mode_does_not_chatter_when_the_desired_course_dithers_at_the_edge():
    """Hysteresis both ways: a desired course that crosses the cone's edge back and forth every step
    (what a LOS course on the way back to the route does) switches CA mode once, not every step."""
    colav = logic()
    system = body(0.0, 0.0, 5.0, 0.0, 25.0)
    rock = {"rock": body(320.0, 0.0)}
    edge = vision_cone(system, rock["rock"], 22.5 * DEG, 5.0).starboard
    switches, last = 0, False
    for k in range(300):
        chi_d = edge + (0.5 * DEG if k % 2 else -0.5 * DEG)
        d = colav.step(float(k) * 0.1 + 100.0, system, chi_d, rock)
        switches += d.ca_mode != last
        last = d.ca_mode
    assert switches <= 2


def test_a_fast_target_is_met_by_its_cpa_time_not_only_its_distance():
    """Late detection: a target closing at 10 m/s enters CA mode t_ca_s before its CPA, beyond d_ca."""
    system = body(0.0, 0.0, 5.0, 0.0, 25.0)
    fast = body(440.0, 80.0, -6.0, -2.0)  # 447 m away, fine crossing angle, CPA 0 m at 40 s
    t_cpa, d_cpa = cpa(system, fast)
    assert t_cpa < 45.0 and d_cpa < 30.0 and math.hypot(440.0, 80.0) > 345.0
    assert logic().step(0.0, system, 0.0, {"f": fast}).ca_mode
    assert not logic(t_ca_s=0.0).step(0.0, system, 0.0, {"f": fast}).ca_mode  # d_ca alone: too late


# --- the rule-following target ---------------------------------------------------------------------

@pytest.mark.parametrize("role, start, velocity, acts", [
    ("head-on", (400.0, 0.0), (-3.0, 0.0), True),
    ("give-way", (250.0, 250.0), (0.0, -3.0), False),  # the formation gives way: the target stands on
    ("stand-on", (250.0, -150.0), (0.0, 3.0), True),  # crossing with the formation on its starboard side
])
def test_a_colregs_target_gives_way_by_the_rules(role, start, velocity, acts):
    from usvcosim.contracts.scenario import Obstacle
    from usvcosim.services.algorithms.obstacles import GiveWay, ObstacleState

    spec = Obstacle(name="x", north_m=start[0], east_m=start[1], speed_mps=math.hypot(*velocity),
                    course_deg=math.degrees(math.atan2(velocity[1], velocity[0])), behaviour="colregs")
    o = ObstacleState.start(spec)
    formation = body(0.0, 0.0, 5.0, 0.0, 25.0)
    assert classify(formation, body(*start, *velocity), 0.2) == role
    rule = GiveWay(range_m=600.0, safety_angle_rad=22.5 * DEG)
    rule.update(o, formation)
    assert rule.active is acts
    if acts:  # turned to starboard: clockwise from its course
        assert wrap_pi(o.target_course - o.course_rad) > 10 * DEG
        own = body(o.north_m, o.east_m, o.speed_mps * math.cos(o.target_course), o.speed_mps *
                   math.sin(o.target_course))
        assert not on_collision_course(own, formation, o.target_course, o.speed_mps, 22.5 * DEG - 1e-6)


@pytest.mark.parametrize("turn_at_s, turn_to_deg", [(45.0, -20.0), (55.0, -30.0), (60.0, -30.0), (70.0, -30.0)])
def test_a_colregs_target_checks_that_its_action_works(turn_at_s, turn_to_deg):
    """Rule 8(d) (and 13: keep clear until finally past): a faster target overtaking from the starboard
    quarter acts to keep clear; then the formation turns to port (for other traffic, as in the seed-42
    campaign's encounter 999) across the course the target holds. The target re-aims and never touches the
    formation's circle (barycenter, half the separation plus a hull); it held its course into it."""
    from usvcosim.contracts.scenario import Obstacle
    from usvcosim.services.algorithms.obstacles import GiveWay, ObstacleState

    spec = Obstacle(name="x", north_m=-92.8, east_m=101.6, speed_mps=5.088, course_deg=347.43, behaviour="colregs")
    o = ObstacleState.start(spec)
    rule = GiveWay(range_m=600.0, safety_angle_rad=22.5 * DEG)
    h, u, course, north, east, closest = 0.1, 4.0, 0.0, 0.0, 0.0, math.inf
    for k in range(3000):
        if k * h >= turn_at_s:  # the formation turns at 1 deg/s to its new course
            course = max(course - 1.0 * DEG * h, turn_to_deg * DEG)
        formation = body(north, east, u * math.cos(course), u * math.sin(course), 25.0)
        rule.update(o, formation)
        o.advance(k * h, h, 3.0 * DEG, 0.1)
        north, east = north + h * u * math.cos(course), east + h * u * math.sin(course)
        closest = min(closest, math.hypot(o.north_m - north, o.east_m - east))
    assert closest > 25.0 + spec.radius_m


def test_a_colregs_target_overtaking_from_astern_keeps_clear_until_past_and_clear():
    """Rule 13(d): a faster target overtaking dead astern on the formation's track gives way once and holds
    it until finally past and clear; it took its old course back at its CPA, which led back towards the
    formation, and had to act again."""
    from usvcosim.contracts.scenario import Obstacle
    from usvcosim.services.algorithms.obstacles import GiveWay, ObstacleState

    o = ObstacleState.start(Obstacle(name="x", north_m=-120.0, east_m=0.0, speed_mps=5.5, course_deg=0.0,
                                     behaviour="colregs"))
    rule = GiveWay(range_m=600.0, safety_angle_rad=22.5 * DEG)
    h, u, actions, was, closest = 0.1, 4.0, 0, False, math.inf
    for k in range(4000):
        rule.update(o, body(k * h * u, 0.0, u, 0.0, 25.0))
        actions += rule.active and not was
        was = rule.active
        o.advance(k * h, h, 3.0 * DEG, 0.1)
        closest = min(closest, math.hypot(o.north_m - (k + 1) * h * u, o.east_m))
    assert actions == 1 and not rule.active and o.north_m > 4000 * h * u  # resumed, ahead of the formation
    assert closest > 25.0 + 5.0 + 0.5 * rule.margin_m


# --- the generator ----------------------------------------------------------------------------------

def test_the_sectors_generator_puts_every_target_on_its_requested_cpa_and_role():
    """An independent oracle: the CPA (5.29)-(5.30) of the drawn start positions and velocities, and the
    COLREGs class (5.17)-(5.24) of the drawn geometry, are what was asked for."""
    spec = Encounters(count=60, seed=7, generator="sectors", dcpa_m=(0.0, 20.0))
    seen = set()
    for i in range(spec.count):
        enc = draw(spec, i)
        assert enc == draw(spec, i)  # a pure function of (seed, index)
        formation = body(0.0, 0.0, enc.own_speed_mps, 0.0, 25.0)
        for t in enc.targets:
            v = (t.speed_mps * math.cos(math.radians(t.course_deg)), t.speed_mps * math.sin(math.radians(t.course_deg)))
            t_cpa, d_cpa = cpa(formation, body(t.north_m, t.east_m, *v))
            assert t_cpa == pytest.approx(t.tcpa_s, rel=1e-6) and d_cpa == pytest.approx(t.dcpa_m, abs=1e-6)
            lo, hi = ROLE_SECTORS[t.role]
            assert lo - 1e-9 <= abs(t.course_difference_rad) if t.role == "head-on" else (
                lo - 1e-9 <= t.course_difference_rad <= hi + 1e-9)
            assert classify(formation, body(t.north_m, t.east_m, *v), 0.2) == t.role
            seen.add((t.role, t.behaviour))
        assert enc.scenario().simulation.duration_s == pytest.approx(enc.duration_s, abs=0.05)
    assert {r for r, _ in seen} == set(ROLE_SECTORS) and {b for _, b in seen} == {"keep", "colregs"}


def test_bad_generator_settings_are_refused_by_name():
    with pytest.raises(ValueError, match="roles"):
        Encounters(roles=["head-on", "ramming"])
    with pytest.raises(ValueError, match="give_way_share"):
        Encounters(give_way_share=1.5)


# --- several targets: the side, the bound, the predicted motion ---------------------------------------

@pytest.mark.parametrize("params", [{"alpha_o_rad": 75.0 * DEG},
                                    {"min_distance_m": 150.0, "min_distance_method": "cpa"}])
def test_a_give_way_formation_turns_starboard_however_wide_the_cone(params):
    """Rule 15: a vessel crossing from starboard is passed astern, by a turn to starboard. With a wide
    cone (a large alpha_o, or alpha_o = atan(delta / d_CPA) of (5.31), ~90 deg on a collision course) the
    starboard way out needs more than 90 deg, and the rule-2 preference for the nearer side of a cone
    turned the formation to port, across the crossing vessel's bow (every give-way run with
    min_distance_method = "cpa" did). Either the starboard turn, or (rule 8(e), where that turn is more than
    90 deg and the slower speed keeps the passing distance) the course held at slow_down_mps."""
    colav = logic(**params)
    system = body(0.0, 0.0, 5.0, 0.0, 25.0)
    crossing = body(250.0, 200.0, 0.0, -3.0)  # from starboard, westward, on collision course
    d = colav.step(0.0, system, 0.0, {"x": crossing}, turning=True)
    assert d.ca_mode and d.colregs == "give-way" and d.turn != "port"
    if d.turn == "starboard":
        assert wrap_pi(d.avoidance_course) > 0.0 and d.speed is None
    else:
        assert d.avoidance_course == 0.0 and d.speed == colav.p.slow_down_mps
    assert logic(**params, slow_down_mps=0.0).step(0.0, system, 0.0, {"x": crossing}, turning=True).turn == "starboard"


def test_a_crossing_vessel_joining_a_port_overtaking_turn_makes_it_a_starboard_turn():
    """Overtaking a slow target, the formation goes round it to port (5.25); a vessel crossing from port
    that the port course leads into joins: rule 17(c) - not to port for a vessel on her own port side -
    so the turn becomes one to starboard (before: on round to port, into the crossing vessel's path)."""
    colav = logic()
    system = body(0.0, 0.0, 5.0, 0.0, 25.0)
    slow = body(300.0, 0.0, 2.0, 0.0)
    first = colav.step(0.0, system, 0.0, {"slow": slow}, turning=True)
    assert first.colregs == "overtaking" and first.turn == "port"
    port_course = first.avoidance_course
    crossing = body(250.0, -200.0, 0.0, 3.0)  # from port, eastward, within d_ca
    assert on_collision_course(system, crossing, port_course, 5.0, 22.5 * DEG)  # the port course leads into it
    again = colav.step(0.1, system, 0.0, {"slow": slow, "crossing": crossing}, turning=True)
    assert again.ca_mode and again.turn == "starboard" and wrap_pi(again.avoidance_course) > 0.0


def test_predicted_clearance_against_a_stepwise_simulation():
    """The closed form (a turn on the circle R_c at U_d the short way, then straight) against an
    independent explicit integration of the same motion at 1 ms."""
    colav = logic(turn_radius_m=125.0, predict_horizon_s=60.0, predict_step_s=1.0)
    system = body(10.0, -5.0, 5.0 * math.cos(0.3), 5.0 * math.sin(0.3), 25.0)
    other = body(200.0, 150.0, -1.0, -2.5)
    for course in (-2.0, -0.5, 0.3, 1.2, 2.9):
        n, e, h, least = system.north_m, system.east_m, system.course, math.inf
        turn = wrap_pi(course - h)
        dt, t = 1e-3, 0.0
        for k in range(60001):
            t = k * dt
            if k % 1000 == 0:
                d = math.hypot(other.north_m + other.velocity_north * t - n, other.east_m + other.velocity_east * t - e)
                least = min(least, d - 30.0)
            step = math.copysign(min(5.0 / 125.0 * dt, abs(turn)), turn)  # turn rate U / R_c until on course
            h_mid = h + 0.5 * step
            n += 5.0 * math.cos(h_mid) * dt
            e += 5.0 * math.sin(h_mid) * dt
            h += step
            turn -= step
        assert colav.sight.predicted_clearance(system, [other], [course])[0] == pytest.approx(least, abs=0.05)


def _every_sample(system, others, courses, u, r, horizon, step):
    """The oracle for predicted_clearance: every (course, time) sample of the same motion, one by one."""
    out = []
    for course in courses:
        turn = wrap_pi(course - system.course)
        sign = 1.0 if turn >= 0.0 else -1.0
        t_turn = abs(turn) * r / u
        least = math.inf
        for k in range(int(horizon / step + 1e-9) + 1):
            t = k * step
            h = system.course + sign * u / r * min(t, t_turn)
            n = system.north_m + sign * r * (math.sin(h) - math.sin(system.course))
            e = system.east_m - sign * r * (math.cos(h) - math.cos(system.course))
            n += u * max(t - t_turn, 0.0) * math.cos(h)
            e += u * max(t - t_turn, 0.0) * math.sin(h)
            for o in others:
                d = math.hypot(o.north_m + o.velocity_north * t - n, o.east_m + o.velocity_east * t - e)
                least = min(least, d - system.radius_m - o.radius_m)
        out.append(least)
    return out


@given(st.integers(0, 2**32 - 1))
def test_predicted_clearance_takes_the_least_of_every_sample(seed):
    """It samples the arc as one track per side and the straight around its closest approach: the same
    least clearance as every (course, sample) pair evaluated one by one - a turn longer than the
    horizon, no turn at all, the reverse course, an obstacle moving with the formation (no closest
    approach on the straight), several obstacles."""
    rng = np.random.default_rng(seed)
    h, speed = rng.uniform(-math.pi, math.pi), rng.uniform(0.5, 8.0)
    system = body(rng.uniform(-100, 100), rng.uniform(-100, 100), speed * math.cos(h), speed * math.sin(h),
                  rng.uniform(5.0, 30.0))
    u, r = rng.uniform(0.5, 8.0), rng.uniform(20.0, 300.0)
    horizon, step = float(rng.choice([7.5, 30.0, 120.0])), float(rng.choice([0.3, 1.0, 2.0]))
    others = [body(*rng.uniform(-600.0, 600.0, 2), *rng.uniform(-8.0, 8.0, 2), rng.uniform(0.0, 10.0))
              for _ in range(rng.integers(1, 4))]
    others.append(body(system.north_m + 60.0, system.east_m, u * math.cos(h + 0.4), u * math.sin(h + 0.4)))
    courses = [*rng.uniform(-4.0, 4.0, rng.integers(1, 40)), h, h + math.pi, h - 0.4 + 1e-12, h + 0.4]
    colav = logic(turn_radius_m=r, predict_horizon_s=horizon, predict_step_s=step, speed_mps=u)
    got = colav.sight.predicted_clearance(system, others, courses)
    assert got == pytest.approx(_every_sample(system, others, courses, u, r, horizon, step), abs=1e-9)
    assert np.all(np.isinf(colav.sight.predicted_clearance(system, [], courses)))


@given(st.integers(0, 2**32 - 1))
def test_the_way_out_scan_answers_course_by_course_as_the_collision_course_test(seed):
    """The sweep for a way out asks every trial course at once (leading_in, numpy): the same answer as
    (5.12a) asked course by course, for obstacles slower and faster than the formation."""
    rng = np.random.default_rng(seed)
    system = body(*rng.uniform(-50.0, 50.0, 2), *rng.uniform(-6.0, 6.0, 2), 25.0)
    others = [body(*rng.uniform(-400.0, 400.0, 2), *rng.uniform(-9.0, 9.0, 2)) for _ in range(rng.integers(1, 4))]
    alpha, speed = rng.uniform(0.0, 0.6), rng.uniform(0.5, 8.0)
    courses = rng.uniform(-math.pi, math.pi, 200)
    lines = [sightline(system, o, alpha) for o in others]
    got = leading_in(lines, speed * np.cos(courses), speed * np.sin(courses))
    want = [any(on_collision_course(system, o, c, speed, alpha) for o in others) for c in courses]
    assert got.tolist() == want


def test_overtaken_by_two_faster_targets_the_course_is_not_turned_past_the_reverse():
    """Two targets 2.2 m/s faster than the formation closing from both quarters (a hit of the seed-42
    campaign): no course clears the critical cones. Before, the search went on round the circle and
    commanded 148 deg, a 135 deg turn on which the target astern on the starboard quarter came within
    -8 m of Odin; now the course of the side with the most predicted clearance, which keeps at least
    the cpa margin."""
    colav = logic(speed_mps=6.0)
    system = Body(651.6, 2.9, 5.82, 1.35, 25.0)
    obstacles = {"t0": Body(547.4, -114.9, 8.21, -0.54, 5.0), "t1": Body(564.2, 143.4, 7.77, -2.80, 5.0)}
    d = colav.step(108.8, system, 0.0, obstacles, turning=True)
    assert d.ca_mode and d.critical_mode
    j = 2 if d.turn == "starboard" else 1
    assert colav.sight.within(system, d.avoidance_course, j)
    clearance = colav.sight.predicted_clearance(system, list(obstacles.values()), [d.avoidance_course])[0]
    assert clearance >= colav.p.cpa_margin_m


def test_the_array_wrap_gives_the_bits_of_wrap_pi():
    """The prediction wraps candidate turns with numpy; a turn of exactly pi must keep wrap_pi's sign
    (-pi, pi], or the formation is predicted to turn the other way round."""
    x = np.concatenate([np.random.default_rng(7).uniform(-40.0, 40.0, 20000),
                        [math.pi, -math.pi, 0.0, 3 * math.pi, -3 * math.pi, 2 * math.pi, -2 * math.pi]])
    assert np.array_equal(wrap_pi_array(x), np.array([wrap_pi(v) for v in x]))
    assert wrap_pi_array(np.array([-math.pi]))[0] == math.pi
