"""SB-MPC (algorithms/sbmpc.py, Johansen et al. 2016): the predicted motion against closed-form geometry,
each cost term against a hand computation on a hand-built case, and the behaviours the paper and the
COLREGS ask for: head-on and give-way turn to starboard, never to port for a vessel crossing from
starboard, a stand-on formation keeps course and speed until the risk grows, hysteresis on the chosen
behaviour."""

from __future__ import annotations

import math

import numpy as np
import pytest

from usvcosim.contracts.scenario import Scenario
from usvcosim.services.algorithms.caa import Body
from usvcosim.services.algorithms.colav_method import ColavInput, Route
from usvcosim.services.algorithms.sbmpc import Sbmpc, SbmpcParameters, predict_own

DEG = math.pi / 180.0
SCENARIO = Scenario.model_validate({"vessels": [{"name": "a", "east_m": -20.0}, {"name": "b", "east_m": 20.0}],
                                    "mission": {"waypoints": [[0.0, 0.0], [5000.0, 0.0]]}})
U = 5.0
FORMATION = Body(0.0, 0.0, U, 0.0, 25.0)  # heading north at 5 m/s, the circle of both hulls and the sweep


def method(**changes: object) -> Sbmpc:
    return Sbmpc(SbmpcParameters.model_validate(changes), SCENARIO)


def vessel(north: float, east: float, course_deg: float, speed: float, radius: float = 5.0) -> Body:
    return Body(north, east, speed * math.cos(course_deg * DEG), speed * math.sin(course_deg * DEG), radius)


def toward(t_cpa: float, course_deg: float, speed: float) -> Body:
    """A vessel on `course_deg` at `speed` that meets the formation's barycenter at t_cpa (sailing north)."""
    back = speed * t_cpa
    return vessel(U * t_cpa - back * math.cos(course_deg * DEG), -back * math.sin(course_deg * DEG), course_deg, speed)


def view(tracks: dict[str, Body], t: float = 0.0) -> ColavInput:
    route = Route(waypoints=((0.0, 0.0), (5000.0, 0.0)), next_waypoint=1, desired_course_rad=0.0,
                  cross_track_error_m=0.0)
    return ColavInput(k=int(round(t * 10)), t_s=t, system=FORMATION, vessels=(), tracks=tracks, route=route,
                      mission_speed_mps=U)


def behaviour(m: Sbmpc, offset_deg: float, factor: float = 1.0) -> int:
    return int(np.flatnonzero(np.isclose(m.offsets, offset_deg * DEG) & np.isclose(m.factors, factor))[0])


# --- the predicted motion ------------------------------------------------------------------------

def test_the_predicted_motion_is_the_turn_on_the_circle_then_the_straight():
    t = np.arange(1, 121) * 2.5
    courses, speeds = np.array([0.0, 60 * DEG, -90 * DEG]), np.array([5.0, 4.0, 2.5])
    n, e, vn, ve = predict_own(FORMATION, 0.0, courses, speeds, 125.0, t)
    assert np.allclose(n[0], U * t) and np.allclose(e[0], 0.0)  # no turn: straight ahead
    for k, side in ((1, 1.0), (2, -1.0)):  # starboard: centre (0, +R); port: (0, -R)
        t_turn = abs(courses[k]) * 125.0 / speeds[k]
        arc = t < t_turn
        assert np.allclose(np.hypot(n[k][arc], e[k][arc] - side * 125.0), 125.0)
        assert np.allclose(np.arctan2(ve[k][~arc], vn[k][~arc]), courses[k])
        assert np.allclose(np.hypot(vn[k], ve[k]), speeds[k])
        # on the straight: from the arc's end at the behaviour's speed
        end_n, end_e = 125.0 * math.sin(abs(courses[k])), side * 125.0 * (1 - math.cos(courses[k]))
        after = t[~arc] - t_turn
        assert np.allclose(n[k][~arc], end_n + speeds[k] * after * math.cos(courses[k]))
        assert np.allclose(e[k][~arc], end_e + speeds[k] * after * math.sin(courses[k]))


# --- the cost terms, by hand ---------------------------------------------------------------------

def test_the_collision_risk_and_cost_of_a_static_obstacle_ahead_by_hand():
    m = method(kappa=0.0, kappa_stand_on=0.0)
    buoy = vessel(600.0, 0.0, 0.0, 0.0)
    total, term = m.hazard(FORMATION, 0.0, 0.0, U, [buoy])
    p = m.p
    contact, d_safe = 25.0 + 5.0, p.d_safe_m + 30.0
    want = 0.0
    for t in m.t:  # straight north at 5 m/s: d(t) = |600 - 5 t|
        d = abs(600.0 - U * t)
        if d <= d_safe:
            want = max(want, p.k_coll * U ** 2 * (d_safe / max(d, contact)) ** p.q / t ** p.p)
    assert term[0, 0] == pytest.approx(want, rel=1e-12) and total[0] == pytest.approx(want, rel=1e-12)
    # a behaviour that passes the buoy beyond d_safe has no collision risk at all
    wide = behaviour(m, 45.0)
    assert term[0, wide] == 0.0


def test_deviation_and_hysteresis_costs_by_hand():
    m = method()
    far = vessel(4000.0, 4000.0, 0.0, 0.0)  # in no behaviour's reach: only f and g remain
    m.last = behaviour(m, 15.0)
    total, term = m.hazard(FORMATION, 0.0, 0.0, U, [far])
    assert not term.any()
    p = m.p
    for offset, factor in ((0.0, 1.0), (30.0, 1.0), (-45.0, 0.5), (15.0, 0.75)):
        chi, change = offset * DEG, (offset - 15.0) * DEG
        f = p.k_p * (1 - factor) + (p.k_chi_starboard if chi >= 0 else p.k_chi_port) * chi ** 2
        g = p.k_dp * abs(factor - 1.0) + (p.k_dchi_starboard if change >= 0 else p.k_dchi_port) * change ** 2
        assert total[behaviour(m, offset, factor)] == pytest.approx(f + g, abs=1e-12), (offset, factor)


def test_a_port_turn_for_a_head_on_or_starboard_crossing_vessel_is_a_colregs_violation():
    m = method(k_coll=1e-12)  # collision cost negligible: the COLREGS term alone
    for target in (toward(120.0, 180.0, 5.0), toward(120.0, 270.0, 4.0)):  # head-on; crossing from starboard
        _, term = m.hazard(FORMATION, 0.0, 0.0, U, [target])
        assert term[0, behaviour(m, -45.0)] >= m.p.kappa  # to port: passed on its wrong side, or ahead of it
        assert term[0, behaviour(m, 60.0)] < m.p.kappa  # well to starboard: no violation


# --- decisions -----------------------------------------------------------------------------------

@pytest.mark.parametrize(("name", "target"), [("head-on", toward(100.0, 180.0, 5.0)),
                                              ("give-way", toward(100.0, 270.0, 4.0)),
                                              ("give-way, fine crossing", toward(100.0, 240.0, 5.0))])
def test_head_on_and_give_way_turn_to_starboard(name, target):
    d = method().decide(view({"x": target}))
    assert d.ca_mode and d.turn == "starboard" and d.course_rad is not None and d.course_rad > 0.0, name
    assert d.obstacle == "x"


@pytest.mark.parametrize("t_cpa", [40.0, 70.0, 100.0, 150.0])
@pytest.mark.parametrize("course", [225.0, 250.0, 270.0, 300.0])
def test_never_a_port_turn_for_a_vessel_crossing_from_starboard(t_cpa, course):
    d = method().decide(view({"x": toward(t_cpa, course, 4.0)}))
    assert d.turn != "port"


def test_a_stand_on_formation_keeps_course_and_speed_until_the_risk_grows():
    m = method()
    target = toward(150.0, 90.0, 4.0)  # crossing from port: the target gives way
    for t in np.arange(0.0, 150.0, 5.0):  # the target keeps on: the formation keeps on while it is far
        here = Body(U * t, 0.0, U, 0.0, 25.0)
        there = Body(target.north_m + target.velocity_north * t, target.east_m + target.velocity_east * t,
                     target.velocity_north, target.velocity_east, 5.0)
        v = view({"x": there}, t)
        d = m.decide(ColavInput(v.k, t, here, (), v.tracks, v.route, U))
        distance = math.hypot(there.north_m - here.north_m, there.east_m - here.east_m)
        if distance > m.p.d_close_m:
            assert not d.ca_mode and d.course_rad is None and d.speed_mps is None, t  # rule 17(a)(i)
        elif d.ca_mode:
            break
    else:
        pytest.fail("the formation never acted for a stand-on target that does not give way")
    assert distance <= m.p.d_close_m and t < 150.0  # it acted once close (17(a)(ii)), before the contact


def test_hysteresis_keeps_the_chosen_behaviour_between_decisions_and_against_a_marginal_change():
    m = method()
    target = toward(100.0, 270.0, 4.0)
    first = m.decide(view({"x": target}, 0.0))
    assert m.decide(view({"x": target}, 2.5)) is first  # before the next decision: held as it was
    assert m.next_decision == pytest.approx(m.p.period_s)
    chosen = m.last
    total, _ = m.hazard(FORMATION, 0.0, 0.0, U, [target])
    neighbours = [k for k in range(len(total)) if k != chosen and m.factors[k] == m.factors[chosen]
                  and abs(m.offsets[k] - m.offsets[chosen]) < 16 * DEG]
    change = {k: m.p.k_dchi_starboard * (m.offsets[k] - m.offsets[chosen]) ** 2 for k in neighbours}
    assert all(change[k] > 0.0 and total[k] >= total[chosen] for k in neighbours)


def test_nothing_within_d_init_keeps_to_the_route():
    d = method().decide(view({"x": vessel(3000.0, 0.0, 180.0, 5.0)}))
    assert not d.ca_mode and d.course_rad is None and d.speed_mps is None and d.log == {}


def test_bad_parameters_are_named():
    with pytest.raises(ValueError, match="course_offsets_deg"):
        SbmpcParameters(course_offsets_deg=[15.0, 30.0])
    with pytest.raises(ValueError, match="speed_factors"):
        SbmpcParameters(speed_factors=[0.5, 0.0])


@pytest.mark.parametrize(("target", "role"), [
    (toward(100.0, 300.0, 4.0), "give-way"),  # from the starboard bow at a fine angle: crossing (rule 15)
    (toward(100.0, 60.0, 4.0), "stand-on"),  # the same from port
    (toward(100.0, 180.0, 5.0), "head-on"),
    (vessel(200.0, 0.0, 0.0, 2.0), "overtaking"),  # dead ahead, slower: the formation comes up from astern
    (vessel(200.0, 30.0, 20.0, 2.0), "overtaking"),  # more than 22.5 deg abaft its beam, at an angle
    (vessel(-200.0, 20.0, 0.0, 8.0), "overtaken"),  # from astern, faster
    (vessel(300.0, 300.0, 0.0, 0.0), "static"),
])
def test_the_situation_by_the_rules_own_definitions(target, role):
    from usvcosim.services.algorithms.caa import rule_situation

    assert rule_situation(FORMATION, target, 0.2) == role
