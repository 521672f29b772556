"""COLAV where the thesis's geometry does not reach (issue 34): the COLREGs role of a vessel crossing at a
fine angle (rule 13(b) before (5.24)), critical mode judged by what the formation does as well as by what
it is told (5.26), a crossing vessel that joins in critical mode (rules 14, 15, 17(c)), and the stand-on
vessel's action after watching the give-way vessel not act (rule 17(a)(ii)). Each case is the pure mode
logic (algorithms.colav) over a point formation that turns on the circle R_c at its commanded speed."""

from __future__ import annotations

import math

import pytest

from usvcosim.services.algorithms.angles import wrap_pi
from usvcosim.services.algorithms.caa import Body, bow_to_bow, classify, cpa, encounter_role
from usvcosim.services.algorithms.colav import Colav, _Active
from usvcosim.services.algorithms.colav_geometry import ColavParameters, distance

DEG = math.pi / 180.0
U = 5.0  # the formation's speed


def moving(north: float, east: float, speed: float, course_deg: float, radius: float = 5.0) -> Body:
    c = course_deg * DEG
    return Body(north, east, speed * math.cos(c), speed * math.sin(c), radius)


def aimed_at(point: tuple[float, float], speed: float, course_deg: float, seconds: float) -> Body:
    """A vessel on `course_deg` at `speed` that reaches `point` in `seconds`."""
    c = course_deg * DEG
    return moving(point[0] - seconds * speed * math.cos(c), point[1] - seconds * speed * math.sin(c), speed,
                  course_deg)


def logic(**kw) -> Colav:
    return Colav(ColavParameters.defaults(**kw))


DECEL = 0.25  # m/s^2: the plant FMU's jets at idle take 5 -> 2.7 m/s in 10 s


def sail(colav: Colav, obstacles: dict[str, Body], seconds: float, h: float = 0.5, route_deg: float = 0.0,
         turns: dict[str, tuple[float, float]] | None = None):
    """The formation (radius 25 m, from the origin on the route's course at U) turns towards the commanded
    course at its speed / R_c and changes speed towards the commanded one (U when none) at DECEL; obstacles
    keep their velocity, except those in `turns` (name: (from t, new course deg)). Yields (t, formation,
    obstacles, decision) per step."""
    n = e = 0.0
    u = U
    course = route = route_deg * DEG
    obs = dict(obstacles)
    for k in range(int(seconds / h)):
        t = k * h
        for name, (at, to) in (turns or {}).items():
            o = obs[name]
            if t >= at:
                obs[name] = moving(o.north_m, o.east_m, o.speed, to)
        system = Body(n, e, u * math.cos(course), u * math.sin(course), 25.0)
        turning = colav.active is not None and colav.active.course is not None and abs(
            wrap_pi(colav.active.course - course)) > 1e-3
        d = colav.step(t, system, route, obs, turning=turning)
        yield t, system, obs, d
        wanted = d.avoidance_course if d.avoidance_course is not None else route
        rate = u / colav.p.turn_radius_m
        course = wrap_pi(course + max(-rate * h, min(rate * h, wrap_pi(wanted - course))))
        u += max(-DECEL * h, min(DECEL * h, (U if d.speed is None else d.speed) - u))
        n, e = n + h * u * math.cos(course), e + h * u * math.sin(course)
        obs = {name: Body(o.north_m + h * o.velocity_north, o.east_m + h * o.velocity_east, o.velocity_north,
                          o.velocity_east, o.radius_m) for name, o in obs.items()}


# --- rule 13(b) before (5.24) ---------------------------------------------------------------------------

FORMATION = Body(0.0, 0.0, U, 0.0, 25.0)


def test_a_vessel_crossing_from_the_starboard_bow_at_a_fine_angle_is_given_way_to():
    """Course difference 55 deg, slower: (5.24)'s sector calls it overtaking, and (5.25) turned the formation
    to port across its bow. The formation is not more than 22.5 deg abaft its beam (rule 13(b)), so it is a
    crossing vessel on the starboard side (rule 15): give way, to starboard."""
    x = aimed_at((300.0, 0.0), 3.0, -55.0, 60.0)  # meets the formation 300 m ahead in 60 s
    t_cpa, d_cpa = cpa(FORMATION, x)
    assert t_cpa == pytest.approx(60.0) and d_cpa < 1.0 and 195.0 < distance(FORMATION, x) < 345.0
    assert classify(FORMATION, x, 0.2) == "overtaking"  # the thesis's sectors
    d = logic().step(0.0, FORMATION, 0.0, {"x": x}, turning=True)
    assert d.ca_mode and d.colregs == "give-way" and d.turn == "starboard"
    assert wrap_pi(d.avoidance_course - 0.0) > 0.0


@pytest.mark.parametrize("target, role", [
    (moving(300.0, 0.0, 2.0, 0.0), "overtaking"),  # dead ahead, same course, slower: the thesis's 8.2.2.2
    (moving(250.0, 40.0, 2.0, -20.0), "overtaking"),  # the formation comes up from its quarter
    (moving(-200.0, 60.0, 8.0, -10.0), "overtaken"),  # comes up from the formation's starboard quarter
    (aimed_at((300.0, 0.0), 3.0, 55.0, 60.0), "stand-on"),  # fine crossing from port
    (aimed_at((300.0, 0.0), 3.0, -55.0, 60.0), "give-way"),  # fine crossing from starboard
    (moving(400.0, 0.0, 3.0, 180.0), "head-on"),  # (5.18) unchanged
    (moving(250.0, 250.0, 3.0, -90.0), "give-way"),  # (5.20) unchanged
])
def test_overtaking_is_rule_13b_and_the_other_sectors_are_the_thesiss(target, role):
    assert encounter_role(FORMATION, target, 0.2, U) == role


def test_a_vessel_met_nearly_end_on_from_the_port_bow_is_head_on_in_doubt():
    """153 deg off reciprocal, on the port bow, each within 30 deg of the other's bow: (5.22)'s sector makes
    the formation stand on. It held course until rule 17(a)(ii)'s action, found the critical cones ~110 deg
    wide either way and took the nearer, to port, round a vessel on its port side (rule 17(c); wide
    encounter 949, and 474 passed 26 m off). Rule 14(c): in doubt, head-on - a starboard turn at d_ca,
    never to port, no critical mode, the cpa margin kept."""
    x = aimed_at((500.0, 0.0), 4.8, 153.0, 100.0)  # meets the formation 500 m ahead in 100 s
    assert classify(FORMATION, x, 0.2) == "stand-on"
    assert encounter_role(FORMATION, x, 0.2, U, in_doubt=False) == "stand-on"
    assert encounter_role(FORMATION, x, 0.2, U) == "head-on"
    colav = logic()
    least, turns = math.inf, set()
    for _, system, obs, d in sail(colav, {"x": x}, 200.0):
        least = min(least, distance(system, obs["x"]))
        if d.ca_mode:
            turns.add(d.turn)
            assert not d.critical_mode and d.colregs == "head-on"
    assert turns == {"starboard"}
    assert least >= 25.0 + 5.0 + colav.p.cpa_margin_m


@pytest.mark.parametrize("course_deg, role, doubt", [(115.0, "stand-on", False), (-115.0, "give-way", False),
                                                     (125.0, "head-on", True), (-125.0, "head-on", True)])
def test_rule_14c_doubt_ends_at_the_bow_sectors(course_deg, role, doubt):
    """Two vessels at the same speed on collision course each see the other (180 - course difference) / 2
    off the bow: 32.5 deg at a difference of 115 deg, beyond the 30 deg sectors (a crossing vessel), 27.5 deg
    at 125 deg, within them (head-on in doubt)."""
    x = aimed_at((400.0, 0.0), U, course_deg, 80.0)
    assert bow_to_bow(FORMATION, x) is doubt
    assert encounter_role(FORMATION, x, 0.2, U) == role


@pytest.mark.parametrize("dcpa", [0.0, 90.0])
def test_a_vessel_to_give_way_to_is_acted_for_early(dcpa):
    """Rule 16 (early and substantial action). A vessel crossing from the starboard bow at 98 deg, 4.6 m/s,
    keeping a course that passes `dcpa` off. Found at d_ca it left ~46 s, while a 90 deg turn on R_c takes
    ~40 s: the turn to pass astern came too late, critical mode took over (wide encounter 17: it crossed
    ahead of the vessel 43 m off). Acted for once its CPA is t_ca_s plus a 90 deg turn away (and nearer than
    the passing distance the cone guards at d_ca), the formation turns to starboard beyond d_ca, never
    goes critical, and passes at least that guarded distance off."""
    colav = logic()
    guarded = colav.p.d_ca_m * math.sin(colav.p.alpha_o_rad)
    x = aimed_at((700.0, dcpa), 4.6, -98.0, 140.0)
    least, first, turns = math.inf, None, set()
    for t, system, obs, d in sail(colav, {"x": x}, 300.0):
        least = min(least, distance(system, obs["x"]))
        if d.ca_mode:
            first = first or (t, distance(system, obs["x"]))
            turns.add(d.turn)
            assert not d.critical_mode, t
    assert first is not None and first[1] > colav.p.d_ca_m and turns == {"starboard"}
    assert least >= guarded


@pytest.mark.parametrize(("speed", "course_deg"), [(8.0, -40.0), (8.0, -50.0)])
def test_a_faster_vessel_from_abaft_the_starboard_beam_is_let_pass_ahead_by_slackening_speed(speed, course_deg):
    """Rule 8(e). A vessel 8 m/s from 12 deg abaft the starboard beam (or on it), crossing ahead on collision
    course: a crossing vessel to give way to (rule 15), whose cone's starboard edge is more than 90 deg off.
    Turned to it, the formation turned into its path (wide encounter 133: 8.6 m off, critical mode; here 33 and
    53 m). With slow_down_mps the course is held at that speed, the vessel passes ahead, and the formation
    passes astern of it at least the distance the cone guards at d_ca, never critical, never to port."""
    x = aimed_at((60.0 * U, 0.0), speed, course_deg, 60.0)
    assert 90.0 <= math.degrees(math.atan2(x.east_m, x.north_m)) <= 112.5  # abaft the beam, within 22.5 deg

    def run(colav: Colav) -> tuple[float, set[tuple[str | None, str, bool]], float | None]:
        least, roles, slowest = math.inf, set(), None
        for _, system, obs, d in sail(colav, {"x": x}, 200.0):
            least = min(least, distance(system, obs["x"]))
            if d.ca_mode:
                roles.add((d.colregs, d.turn, d.critical_mode))
                slowest = d.speed if slowest is None or d.speed is None else min(slowest, d.speed)
        return least, roles, slowest

    course_only = logic(slow_down_mps=0.0)
    turned = course_only.step(0.0, FORMATION, 0.0, {"x": x}, turning=True)
    assert turned.colregs == "give-way" and turned.turn == "starboard" and turned.avoidance_course > 0.5 * math.pi
    colav = logic()
    guarded = colav.p.d_ca_m * math.sin(colav.p.alpha_o_rad)
    least_turned, _, _ = run(course_only)
    least, roles, slowest = run(colav)
    assert roles == {("give-way", "none", False)} and slowest == colav.p.slow_down_mps
    assert least >= guarded > least_turned


@pytest.mark.parametrize(("speed", "course_deg", "seconds"), [(6.0, -60.0, 60.0), (7.0, -60.0, 50.0)])
def test_a_faster_crossing_vessel_a_turn_cannot_pass_astern_of_is_let_pass_ahead_by_slackening_speed(
        speed, course_deg, seconds):
    """Rule 8(e), where the turn is within 90 deg but falls short. A vessel crossing from 69-76 deg on the
    starboard bow, faster than the formation, on collision course 280-380 m off: the starboard turn to its
    cone's edge, predicted to pass closer than the distance the cone guards at d_ca by more than the cpa
    margin, passed 70-106 m centre to centre, in critical mode (wide encounters 123, 890: crossed ahead of the
    vessel in critical mode). Slackening speed on the course held, predicted to keep that distance, lets it
    pass ahead: never critical, at least that distance off."""
    x = aimed_at((seconds * U, 0.0), speed, course_deg, seconds)
    assert encounter_role(FORMATION, x, 0.2, U) == "give-way"

    def run(colav: Colav) -> tuple[float, set[tuple[str | None, bool, bool]]]:
        least, kinds = math.inf, set()
        for _, system, obs, d in sail(colav, {"x": x}, 250.0):
            least = min(least, distance(system, obs["x"]))
            if d.ca_mode:
                kinds.add((d.turn, d.critical_mode, d.speed is not None))
        return least, kinds

    colav = logic()
    first = logic(slow_down_mps=0.0).step(0.0, FORMATION, 0.0, {"x": x}, turning=True)
    assert first.turn == "starboard" and 0.0 < first.avoidance_course <= 0.5 * math.pi  # within 90 deg
    assert logic().step(0.0, FORMATION, 0.0, {"x": x}, turning=True).speed == colav.p.slow_down_mps
    least_turned, kinds_turned = run(logic(slow_down_mps=0.0))
    least, kinds = run(colav)
    assert kinds == {("none", False, True)} and least >= colav.sight.guarded_m
    assert least_turned < colav.sight.guarded_m and any(critical for _, critical, _ in kinds_turned)


def test_in_critical_mode_only_what_is_within_d_critical_gets_the_critical_angle():
    """(5.26)-(5.27): the critical safety angle is for the obstacle within d_critical. A member farther off (a
    head-on vessel met early, 600 m away) kept alpha_critical's cone, 52.5 deg wide at any range, and the way
    out was steered round it into a late turner (wide encounter 574, 6.7 m clear; 24.3 m now)."""
    sight = logic().sight
    near, far = moving(150.0, 0.0, 5.0, 180.0), moving(600.0, 0.0, 5.0, 180.0)
    assert sight.alpha(FORMATION, near, True) == pytest.approx(sight.p.alpha_critical_rad)
    assert sight.alpha(FORMATION, far, True) == pytest.approx(sight.p.alpha_o_rad)
    assert sight.alpha(FORMATION, near, False) == pytest.approx(sight.p.alpha_o_rad)


def test_ca_mode_is_not_left_for_a_vessel_out_of_reach_only_on_the_course_held():
    """Leaving CA mode because every member is out of reach (5.13-5.15's shortcut) judges reach on the route
    the formation would take again. Gone round to port for a vessel it overtook, it ran west beside a faster
    vessel crossing from starboard, also heading west: no CPA within reach on that course, so it left, turned
    back to its route across that vessel's bow and met it 28 m off in critical mode (DNV situation 28, 6.9 m
    clear; 192.8 m now). On the route the vessel is a give-way target met early (rule 16): CA mode goes on."""
    colav = logic()
    system = moving(0.0, 0.0, U, -84.0, radius=25.0)
    x = moving(387.0 * math.cos(55.0 * DEG), 387.0 * math.sin(55.0 * DEG), 7.0, -89.0)
    assert not colav.sight.reachable(system, x)  # on the course held
    colav.active = _Active(["x"], "give-way", 1, -89.0 * DEG, 0.0, False, "x")  # the hold (5.29) has run out
    d = colav.step(100.0, system, 10.8 * DEG, {"x": x})  # the route, north-north-east
    assert d.ca_mode and d.avoidance_course == pytest.approx(-89.0 * DEG)


# --- critical mode by the formation's own motion ------------------------------------------------------

def test_critical_mode_sees_the_formation_still_heading_into_the_cone_during_the_entry_turn():
    """Found at d_ca, a fast target crossing at a fine angle: the command is at once the cone's edge, but the
    formation turns on R_c and its own velocity still leads into the cone when the target is within
    d_critical. (5.26) with the command alone never saw it: the target passed at the nominal safety angle
    with the turn only half made. Judged by the formation's motion too, critical mode takes over there.
    (Found at d_ca: without the early action for a vessel to give way to, which meets it sooner.)"""
    colav = logic(t_ca_s=0.0, give_way_early=False)
    x = aimed_at((400.0, 0.0), 9.0, -150.0, 80.0)
    crit = None
    for t, system, obs, d in sail(colav, {"x": x}, 120.0):
        if d.critical_mode:
            crit = (t, distance(system, obs["x"]))
            break
        assert not d.ca_mode or d.colregs in ("give-way", "head-on")  # 150 deg off: in doubt head-on, 14(c)
    assert crit is not None, "the formation headed into the cone within d_critical without critical mode"
    assert crit[1] <= colav.p.d_critical_m


def test_critical_mode_is_an_action_or_it_is_not_entered():
    """(5.27) as rule 17(a)(ii)'s action: where the nearest way out of the critical cones is the course the
    formation sails (a cone beside it), going critical changes nothing but locks that course as the one
    held. Wide encounter 69: a stand-on formation went critical 294 m from a vessel turning late towards it,
    held its course as the way out, and turned only as the vessel came within 50 m (a hit). As rule
    17(a)(ii)'s action (`act`: the stand-on formation's, before d_critical), a way out within
    give_way_change_deg of its course is no action and critical mode waits; within d_critical or found late
    (no `act`), it is entered as before."""
    system = FORMATION
    buoy = {"b": Body(26.0, 147.7, 0.0, 0.0, 5.0)}  # 150 m off at 80 deg: its critical cone spans 16-144 deg
    for act, critical in ((True, False), (False, True)):
        colav = logic()
        colav.active = _Active(["b"], "static", 2, 30.0 * DEG, 0.0, False, "b")
        colav._enter_critical(0.0, system, buoy, ["b"], act=act)
        a = colav.active
        assert a.critical is critical
        assert a.course == (pytest.approx(0.0, abs=1e-9) if critical else 30.0 * DEG)  # the course sailed, or kept
        assert a.j == 2


def test_a_formation_already_clear_of_the_cone_does_not_go_critical_by_its_motion():
    """The same rule does not fire for a formation whose turn is done: a slow give-way target met at d_ca
    (the thesis's 8.2.2.3) is passed without critical mode."""
    colav = logic(t_ca_s=0.0)
    x = moving(700.0, 350.0, 3.0, -90.0)
    decisions = [d for *_, d in sail(colav, {"x": x}, 250.0)]
    assert any(d.ca_mode for d in decisions) and not any(d.critical_mode for d in decisions)


# --- a crossing vessel that joins in critical mode -----------------------------------------------------

def test_a_crossing_vessel_that_joins_in_critical_mode_turns_the_formation_to_starboard():
    """Critical mode for a buoy found late just to starboard: the nearest way out is to port. A vessel
    crossing from the starboard bow that this port course leads into joins: the formation must not cross
    ahead of it (rule 15) - it turns to starboard (a turn of 67 deg whose predicted motion passes both more
    than cpa_margin_m off), and the two are not passed starboard to starboard."""
    colav = logic()
    buoy = moving(180.0, 15.0, 0.0, 0.0)  # within d_critical, just to starboard
    first = colav.step(0.0, FORMATION, 0.0, {"buoy": buoy}, turning=True)
    assert first.critical_mode and first.turn == "port"
    port = first.avoidance_course
    x = aimed_at((300.0 * math.cos(port), 300.0 * math.sin(port)), 4.0, -100.0, 55.0)  # onto the port course
    assert encounter_role(FORMATION, x, 0.2, U) == "give-way" and colav.sight.leads_in(
        FORMATION, {"x": x}, ["x"], port, True)
    d = colav.step(0.5, FORMATION, 0.0, {"buoy": buoy, "x": x}, turning=True)
    assert d.critical_mode and d.turn == "starboard" and wrap_pi(d.avoidance_course) > 0.0
    assert {e.obstacle: e.turn for e in colav.log} == {"buoy": "starboard", "x": "starboard"}


# --- rule 17(a)(ii): the stand-on vessel acts once it is apparent the other does not ------------------

FROM_PORT = aimed_at((375.0, 0.0), 3.0, 90.0, 75.0)  # crossing from port, eastward, on collision course


def test_the_stand_on_formation_watches_before_it_acts_and_acts_before_d_critical():
    """CA mode starts at d_ca with the CPA already less than stand_on_tcpa_s away: that alone is not
    rule 17(a)(ii) - nothing shows yet that the give-way vessel does not act. The formation keeps course and
    speed for stand_on_watch_s, then acts (critical mode) while still beyond d_critical."""
    colav = logic()
    entered = acted = None
    for t, system, obs, d in sail(colav, {"x": FROM_PORT}, 120.0):
        if d.ca_mode and entered is None:
            entered = t
            assert d.colregs == "stand-on" and not d.critical_mode
            assert cpa(system, obs["x"])[0] < colav.p.stand_on_tcpa_s
        if d.critical_mode:
            acted = (t, distance(system, obs["x"]))
            break
        if d.ca_mode:
            assert d.avoidance_course == pytest.approx(0.0)  # kept course (5.23)
    assert entered is not None and acted is not None
    assert acted[0] - entered >= colav.p.stand_on_watch_s
    assert acted[1] > colav.p.d_critical_m


def test_a_vessel_found_late_is_not_watched_past_the_last_moment_a_full_action_takes():
    """Closing at 8.8 m/s and found by its CPA time beyond d_ca, a vessel crossing from the port bow: a watch
    of stand_on_watch_s would leave less time than a 90 deg turn on R_c takes (6.58); the formation acts once
    the CPA is that near, before the watch is over."""
    colav = logic()
    fast = aimed_at((225.0, 0.0), 6.0, 60.0, 45.0)
    entered = acted = None
    for t, system, obs, d in sail(colav, {"x": fast}, 90.0):
        if d.ca_mode and entered is None:
            entered = t
            assert d.colregs == "stand-on" and not d.critical_mode
            assert colav.turn_90_s < cpa(system, obs["x"])[0] < colav.turn_90_s + colav.p.stand_on_watch_s
        if d.critical_mode:
            acted = t
            assert cpa(system, obs["x"])[0] <= colav.turn_90_s + 0.5
            break
    assert entered is not None and acted is not None and acted - entered < colav.p.stand_on_watch_s


def test_a_give_way_vessel_that_acts_is_not_met_by_the_stand_on_action():
    """The give-way vessel turns to starboard (rule 16) 8.5 s after the formation started watching (at d_ca):
    the watch restarts with its new course, and as it now passes astern the formation keeps course and
    speed to the end (rule 17(a)(i))."""
    colav = logic()
    decisions = [d for *_, d in sail(colav, {"x": FROM_PORT}, 120.0, turns={"x": (24.5, 150.0)})]
    assert any(d.ca_mode for d in decisions)
    assert not any(d.critical_mode for d in decisions)
    assert all(d.avoidance_course == pytest.approx(0.0) for d in decisions if d.ca_mode)


def test_with_the_thesiss_setting_the_stand_on_formation_acts_only_at_d_critical():
    colav = logic(stand_on_tcpa_s=0.0)
    for _, system, obs, d in sail(colav, {"x": FROM_PORT}, 120.0):
        if d.critical_mode:
            assert distance(system, obs["x"]) <= colav.p.d_critical_m
            break
    else:
        pytest.fail("never acted")


def test_during_a_waypoint_turn_the_role_and_the_course_kept_are_the_next_legs():
    """Issue 34 item 5: mid-turn from north to east (heading 45 deg, the leg turned onto 90 deg), a vessel on
    collision course crossing the east leg from port (course 180 deg): the formation stands on, and keeps the
    course it is steadying on - the next leg's - not the mid-turn heading, which took it off its route."""
    mid = math.radians(45.0)
    system = Body(0.0, 0.0, 5.0 * math.cos(mid), 5.0 * math.sin(mid), 25.0)
    target = {"t": Body(200.0, 200.0, -5.0, 0.0, 5.0)}
    d = Colav(ColavParameters.defaults()).step(0.0, system, mid, target, leg_course=math.radians(90.0))
    assert d.ca_mode and d.colregs == "stand-on"
    assert d.avoidance_course == pytest.approx(math.radians(90.0))
    held = Colav(ColavParameters.defaults()).step(0.0, system, mid, target)  # off a waypoint turn: its own course
    assert held.colregs == "stand-on" and held.avoidance_course == pytest.approx(mid)


# --- rule 2: the side an overtaking goes round, with a crossing vessel to come -------------------------

def _overtake(colav: Colav, obstacles: dict[str, Body]) -> tuple[set[str | None], dict[str, float], float | None]:
    """The turns made, the least distance to each obstacle, and where the formation crossed the track of
    `x` (if there): metres along x's course from x, negative astern of it."""
    turns, least, crossed, prev = set(), {n: math.inf for n in obstacles}, None, None
    for _, system, obs, d in sail(colav, obstacles, 300.0):
        least = {n: min(v, distance(system, obs[n])) for n, v in least.items()}
        if d.ca_mode:
            turns.add(d.turn)
        if "x" in obs:
            o = obs["x"]
            c = math.atan2(o.velocity_east, o.velocity_north)
            dn, de = system.north_m - o.north_m, system.east_m - o.east_m
            lateral = -dn * math.sin(c) + de * math.cos(c)
            if prev is not None and (prev > 0.0) != (lateral > 0.0):
                crossed = dn * math.cos(c) + de * math.sin(c)
            prev = lateral
    return turns, least, crossed


def test_an_overtaking_goes_round_to_starboard_when_a_crossing_vessel_it_gives_way_to_is_coming(monkeypatch):
    """A slow vessel (1.8 m/s) 330 m off on the port bow, on nearly the formation's course: overtaking, and
    (5.25) goes round to port. A vessel to give way to, crossing from the starboard bow at 3.5 m/s, 711 m off
    (beyond d_ca, not yet avoided), will meet the formation in 90 s on its course. Going round to port, the formation
    crossed that vessel's track ahead of it (wide encounters 193, 768: the turn counted to port for a vessel to
    give way to, rule 15). With the crossing vessel in sight it goes round to starboard and passes astern."""
    slow = moving(330.0 * math.cos(-15.0 * DEG), 330.0 * math.sin(-15.0 * DEG), 1.8, 7.0)
    x = aimed_at((90.0 * U, 0.0), 3.5, -136.0, 90.0)
    colav = logic()
    assert encounter_role(FORMATION, slow, 0.2, U) == "overtaking"
    assert encounter_role(FORMATION, x, 0.2, U) in ("give-way", "head-on")  # 136 deg: head-on in doubt, 14(c)
    assert colav.p.d_ca_m < distance(FORMATION, x) and not colav.sight.reachable(FORMATION, x)
    alone, _, _ = _overtake(logic(), {"s": slow})
    assert alone == {"port"}  # (5.25), as the thesis has it
    turns, least, crossed = _overtake(colav, {"s": slow, "x": x})
    assert turns == {"starboard"} and crossed is not None and crossed < 0.0
    assert min(least.values()) >= colav.sight.guarded_m
    monkeypatch.setattr(Colav, "_crossing_next", lambda *a: False)  # the entry before this rule
    turns, _, crossed = _overtake(logic(), {"s": slow, "x": x})
    assert turns == {"port"} and crossed is not None and crossed > 0.0
