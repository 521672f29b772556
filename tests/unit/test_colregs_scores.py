"""The COLREGs scores (services/algorithms/colregs_scores.py) on hand-built trajectories whose score is
known from the formulas' definitions (Woerner 2016, 2019): straight lines and single turns, with the
clearance computed independently (centre distance minus radii)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from usvcosim.contracts.campaign import Scores
from usvcosim.services.algorithms.colregs_scores import Track, classify, safety_score, score_encounter

P = Scores()
DT = 0.1


def track(north: float, east: float, legs: list[tuple[float, float, float]], t_end: float) -> Track:
    """Start at (north, east); legs: (from time [s], course [deg], speed [m/s]); sampled every DT."""
    t = np.arange(0.0, t_end + DT / 2, DT)
    course = np.zeros_like(t)
    speed = np.zeros_like(t)
    for t0, c, u in legs:
        course[t >= t0 - 1e-9] = math.radians(c)
        speed[t >= t0 - 1e-9] = u
    n = np.empty_like(t)
    e = np.empty_like(t)
    n[0], e[0] = north, east
    for i in range(1, len(t)):  # the velocity of sample i-1 held over the interval
        n[i] = n[i - 1] + speed[i - 1] * math.cos(course[i - 1]) * DT
        e[i] = e[i - 1] + speed[i - 1] * math.sin(course[i - 1]) * DT
    return Track(t, n, e, course, speed)


def clearance(a: Track, b: Track, radii: float = 10.0) -> np.ndarray:
    return np.hypot(a.north - b.north, a.east - b.east) - radii


def test_the_safety_score_is_woerners_piecewise_line():
    # r_min 50, r_nm 20, r_col 0, gamma_nm 0.4, gamma_col 0.6
    assert safety_score(80.0, P) == 1.0 and safety_score(50.0, P) == 1.0
    assert safety_score(35.0, P) == pytest.approx(1.0 - 0.4 * 15 / 30)
    assert safety_score(20.0, P) == pytest.approx(0.6)
    assert safety_score(10.0, P) == pytest.approx(1.0 - 0.4 - 0.6 * 0.5)
    assert safety_score(0.0, P) == 0.0 and safety_score(-5.0, P) == 0.0


@pytest.mark.parametrize(("target", "role"), [
    ((1000.0, 0.0, 180.0, 5.0), "head-on"),
    ((500.0, 500.0, 270.0, 5.0), "give-way"),  # from starboard, crossing to port
    ((500.0, -500.0, 90.0, 5.0), "stand-on"),  # from port
    ((300.0, 0.0, 0.0, 2.0), "overtaking"),  # ahead, slower, same course
    ((-300.0, 0.0, 0.0, 8.0), "overtaken"),  # astern, faster
    ((400.0, 30.0, 0.0, 0.0), "static"),
])
def test_the_role_follows_the_geometry_of_rules_13_to_15(target, role):
    n, e, c, u = target
    own = track(0.0, 0.0, [(0.0, 0.0, 5.0)], 1.0)
    tgt = track(n, e, [(0.0, c, u)], 1.0)
    assert classify(own, tgt, 0, P) == role


def test_a_head_on_without_action_on_collision_course_scores_zero():
    own = track(0.0, 0.0, [(0.0, 0.0, 5.0)], 150.0)
    tgt = track(1400.0, 0.0, [(0.0, 180.0, 5.0)], 150.0)
    s = score_encounter(own, tgt, clearance(own, tgt), P)
    assert s.role == "head-on" and s.manoeuvre_t_s is None
    assert s.safety == 0.0 and s.p_delay == 1.0 and s.p_not_apparent == 1.0 and s.p_not_starboard == 1.0
    assert s.rule == 0.0 and s.rule8 == 0.0


def test_an_early_large_starboard_turn_in_a_head_on_scores_full_marks():
    """Turn 45 deg to starboard right after detection (600 m), pass port to port beyond r_min."""
    own0 = track(0.0, 0.0, [(0.0, 0.0, 5.0)], 200.0)
    tgt = track(1400.0, 0.0, [(0.0, 180.0, 5.0)], 200.0)
    t_detect = float(own0.t[np.nonzero(np.hypot(tgt.north - own0.north, tgt.east - own0.east) <= 600.0)[0][0]])
    own = track(0.0, 0.0, [(0.0, 0.0, 5.0), (t_detect + DT, 45.0, 5.0), (t_detect + 60.0, 0.0, 5.0)], 200.0)
    s = score_encounter(own, tgt, clearance(own, tgt), P)
    assert s.role == "head-on" and s.detect_t_s == pytest.approx(t_detect)
    assert s.clearance_cpa_m > P.safe_range_m and s.safety == 1.0
    assert s.course_change_deg == pytest.approx(45.0)
    assert s.p_not_apparent == 0.0 and s.p_not_starboard == 0.0
    assert s.p_delay < 0.01  # acted one sample (0.1 s, 1 m of closing) after detection
    assert s.p_starboard_passing < 0.05  # port to port, nearly abeam
    assert s.rule > 0.99


def test_a_small_late_turn_is_penalised_by_rule_8():
    """A 10 deg turn, when half the range to the CPA has gone: late and not readily apparent."""
    own0 = track(0.0, 0.0, [(0.0, 0.0, 5.0)], 200.0)
    tgt = track(1400.0, 10.0, [(0.0, 180.0, 5.0)], 200.0)
    rng0 = np.hypot(tgt.north - own0.north, tgt.east - own0.east)
    t_half = float(own0.t[np.nonzero(rng0 <= 300.0)[0][0]])
    own = track(0.0, 0.0, [(0.0, 0.0, 5.0), (t_half, 10.0, 5.0)], 200.0)
    s = score_encounter(own, tgt, clearance(own, tgt), P)
    assert s.p_not_apparent == pytest.approx(1.0 - (10.0 / 30.0) ** 2)  # Minne's quadratic form
    rng = np.hypot(tgt.north - own.north, tgt.east - own.east)
    r0, r_m, r_c = (rng[int(round(t / DT))] for t in (s.detect_t_s, s.manoeuvre_t_s, s.cpa_t_s))
    assert r0 == pytest.approx(600.0, abs=1.0)
    assert s.p_delay == pytest.approx((r0 - r_m) / (r0 - r_c))
    assert 0.4 < s.p_delay < 0.7
    assert s.rule8 == pytest.approx(1.0 - 0.5 * s.p_delay - 0.5 * s.p_not_apparent)


def test_give_way_passing_astern_keeps_clear_and_passing_ahead_is_penalised():
    # the target from starboard, heading west, on collision course at t = 100 s
    tgt = track(500.0, 500.0, [(0.0, 270.0, 5.0)], 250.0)
    # detection at 600 m (t = 15 s); turn hard to starboard soon after, pass astern
    astern = track(0.0, 0.0, [(0.0, 0.0, 5.0), (30.0, 90.0, 5.0), (130.0, 0.0, 5.0)], 250.0)
    s = score_encounter(astern, tgt, clearance(astern, tgt), P)
    assert s.role == "give-way" and s.p_ahead == 0.0 and s.safety == 1.0
    assert s.p_not_apparent == 0.0 and s.rule == pytest.approx(s.rule8)
    ahead = track(0.0, 0.0, [(0.0, 0.0, 5.0), (30.0, -60.0, 5.0), (90.0, 0.0, 5.0)], 250.0)  # to port, cuts ahead
    a = score_encounter(ahead, tgt, clearance(ahead, tgt), P)
    assert a.role == "give-way" and a.p_ahead == 1.0
    assert a.rule == pytest.approx(max(0.0, a.safety * a.rule8 - P.gamma_ahead))
    assert a.rule < s.rule


def test_stand_on_keeping_course_and_speed_scores_one_and_an_early_port_turn_loses_marks():
    tgt = track(800.0, -800.0, [(0.0, 90.0, 5.0)], 250.0)  # from port, passes ahead of the own ship
    keep = track(0.0, 0.0, [(0.0, 0.0, 4.0)], 250.0)
    s = score_encounter(keep, tgt, clearance(keep, tgt), P)
    assert s.role == "stand-on" and s.clearance_cpa_m >= P.safe_range_m
    assert s.p_stand_on == 0.0 and s.p_port_turn == 0.0 and s.rule == 1.0
    # turn 30 deg to port long before the act range (300 m): both penalties of rule 17, in full
    rng = np.hypot(tgt.north - keep.north, tgt.east - keep.east)
    t_early = float(keep.t[np.nonzero(rng <= 550.0)[0][0]])
    port = track(0.0, 0.0, [(0.0, 0.0, 4.0), (t_early, -30.0, 4.0)], 250.0)
    p = score_encounter(port, tgt, clearance(port, tgt), P)
    assert p.role == "stand-on" and p.p_stand_on == pytest.approx(1.0) and p.p_port_turn == 1.0
    assert p.rule == pytest.approx(p.safety * (1.0 - P.gamma_stand_on - P.gamma_port_turn))


def test_overtaking_and_cutting_in_close_ahead_is_passing_ahead():
    tgt = track(200.0, 0.0, [(0.0, 0.0, 2.0)], 300.0)
    # from astern: 30 deg to starboard at once, 72 m out, and on past the target
    legs = [(0.0, 0.0, 6.0), (1.0, 30.0, 6.0), (25.0, 0.0, 6.0)]
    clean = track(0.0, 0.0, legs, 300.0)
    s = score_encounter(clean, tgt, clearance(clean, tgt), P)
    assert s.role == "overtaking" and s.p_ahead == 0.0 and s.safety == 1.0
    # the same, then back across the target's track about 120 m ahead of it
    cut = track(0.0, 0.0, [*legs, (75.0, -45.0, 6.0), (95.0, 0.0, 6.0)], 300.0)
    c = score_encounter(cut, tgt, clearance(cut, tgt), P)
    assert c.role == "overtaking" and c.p_ahead == 1.0
    assert c.rule == pytest.approx(s.rule - P.gamma_ahead)


def test_a_target_never_within_the_detection_range_is_not_scored():
    own = track(0.0, 0.0, [(0.0, 0.0, 5.0)], 50.0)
    far = track(5000.0, 5000.0, [(0.0, 0.0, 5.0)], 50.0)
    s = score_encounter(own, far, clearance(own, far), P)
    assert s.role == "none" and s.rule is None and s.safety is None


def test_the_breaches_a_campaign_counts_are_crossing_ahead_and_turning_to_port_for_a_vessel_to_give_way_to():
    """rows.breaches, on the trajectories above: passing astern of a give-way target breaks nothing; cutting
    ahead of it to port is both breaches; a head-on vessel passed after a port turn of COLAV's is a port
    turn; a stand-on vessel's port turn is rule 17(c)'s penalty, not one of these two."""
    from usvcosim.services.studies.rows import breaches

    tgt = track(500.0, 500.0, [(0.0, 270.0, 5.0)], 250.0)
    astern = track(0.0, 0.0, [(0.0, 0.0, 5.0), (30.0, 90.0, 5.0), (130.0, 0.0, 5.0)], 250.0)
    ahead = track(0.0, 0.0, [(0.0, 0.0, 5.0), (30.0, -60.0, 5.0), (90.0, 0.0, 5.0)], 250.0)
    s, a = (score_encounter(own, tgt, clearance(own, tgt), P) for own in (astern, ahead))
    assert breaches(s.role, s.p_ahead, s.course_change_deg, None, P) == (False, False)
    assert breaches(a.role, a.p_ahead, a.course_change_deg, None, P) == (True, True)  # by the trajectory
    assert breaches(a.role, a.p_ahead, a.course_change_deg, "starboard", P) == (True, False)  # by COLAV's log
    assert breaches("head-on", None, 40.0, "port", P) == (False, True)
    assert breaches("stand-on", 1.0, -40.0, "port", P) == (False, False)
    assert breaches("give-way", 0.0, -(P.course_apparent_deg - 1.0), None, P) == (False, False)  # not apparent
