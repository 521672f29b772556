"""The COLREGs scores (services/algorithms/colregs_scores.py) on hand-built trajectories whose score is
known from the formulas' definitions (Woerner 2016, 2019, as the NTNU evaluator computes them): straight
lines and single turns, with the clearance computed independently (centre distance minus radii)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from usvcosim.contracts.campaign import Scores
from usvcosim.services.algorithms.colregs_scores import Track, classify, pose_score, safety_score, score_encounter

# the hand computations below use round ranges; the defaults are checked against the evaluator's apart
P = Scores(detect_range_m=600.0, act_range_m=300.0, near_miss_range_m=20.0, collision_range_m=0.0)
DT = 0.1


def test_the_default_ranges_are_the_evaluators_scaled_by_one_rule_and_its_constants_unscaled():
    """AutoVerification's defaults (ships of ~100 m): r_min 1000, r_nm 800, r_col 200, detection (COLREGs
    stage 2) 7000, stage 3 3000 m; x 50 / 1000 for this formation."""
    d = Scores()
    scale = d.safe_range_m / 1000.0
    assert (d.near_miss_range_m, d.collision_range_m) == pytest.approx((800.0 * scale, 200.0 * scale))
    assert (d.detect_range_m, d.act_range_m) == pytest.approx((7000.0 * scale, 3000.0 * scale))
    assert d.risk_range_m == pytest.approx(5000.0 * scale)
    assert (d.gamma_near_miss, d.gamma_collision, d.weight_range, d.weight_pose) == (0.4, 0.6, 0.5, 0.5)
    assert (d.gamma_not_starboard, d.gamma_delay_head_on, d.gamma_starboard_passing) == (0.6, 0.2, 1.0)
    assert (d.gamma_ahead_overtaking, d.gamma_ahead_crossing, d.not_apparent_max) == (0.3, 0.5, 0.5)
    assert (d.starboard_deg, d.course_apparent_deg, d.course_minor_deg) == (20.0, 30.0, 2.0)
    assert d.crossing_ahead_deg == (-25.0, 165.0) and d.overtaking_ahead_deg == 45.0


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


def test_the_pose_score_is_one_minus_cosine_of_each_bearing_cut_at_the_beam():
    assert pose_score(0.0, 0.0, P) == 0.0  # dead ahead of each other
    assert pose_score(math.pi / 2, -math.pi / 2, P) == pytest.approx(1.0)
    assert pose_score(math.radians(45.0), math.radians(150.0), P) == pytest.approx(1.0 - math.cos(math.radians(45.0)))
    assert pose_score(math.radians(-60.0), math.radians(30.0), P) == pytest.approx(0.5 * (1.0 - math.sqrt(3) / 2))


def test_a_head_on_without_action_on_collision_course_scores_zero():
    own = track(0.0, 0.0, [(0.0, 0.0, 5.0)], 150.0)
    tgt = track(1400.0, 0.0, [(0.0, 180.0, 5.0)], 150.0)
    s = score_encounter(own, tgt, clearance(own, tgt), P)
    assert s.role == "head-on" and s.manoeuvre_t_s is None
    assert s.safety_range == 0.0 and s.safety_pose == 0.0 and s.safety == 0.0  # met bow to bow
    assert s.p_delay == 1.0 and s.p_not_starboard == 1.0
    assert s.p_not_apparent == pytest.approx(0.5 * 0.5)  # R_max for course and for speed, both kept
    assert s.p_starboard_passing == pytest.approx(1.0 - 1.0 / 16.0)  # sin 0 = 0 for both bearings
    assert s.rule == 0.0 and s.rule8 == 0.0


def test_an_early_large_starboard_turn_in_a_head_on_scores_full_marks():
    """Turn 45 deg to starboard right after detection (600 m), pass port to port beyond r_min."""
    own0 = track(0.0, 0.0, [(0.0, 0.0, 5.0)], 200.0)
    tgt = track(1400.0, 0.0, [(0.0, 180.0, 5.0)], 200.0)
    t_detect = float(own0.t[np.nonzero(np.hypot(tgt.north - own0.north, tgt.east - own0.east) <= 600.0)[0][0]])
    own = track(0.0, 0.0, [(0.0, 0.0, 5.0), (t_detect + DT, 45.0, 5.0), (t_detect + 60.0, 0.0, 5.0)], 200.0)
    s = score_encounter(own, tgt, clearance(own, tgt), P)
    assert s.role == "head-on" and s.detect_t_s == pytest.approx(t_detect)
    assert s.clearance_cpa_m > P.safe_range_m and s.safety_range == 1.0
    assert s.course_change_deg == pytest.approx(45.0)
    assert s.p_not_apparent == 0.0 and s.p_not_starboard == 0.0
    assert s.p_delay < 0.01  # acted one sample (0.1 s, 1 m of closing) after detection
    assert s.alpha_cpa_deg < -60.0 and s.beta_cpa_deg < -60.0  # port to port
    assert s.p_starboard_passing < 0.05
    assert s.rule == pytest.approx(1.0 - 0.2 * s.p_delay - s.p_starboard_passing)
    assert s.rule > 0.95


def test_a_target_avoided_from_beyond_the_detection_range_is_judged_from_where_avoiding_began():
    """COLAV met a head-on vessel early (rule 16), 900 m off, beyond the 600 m detection range, and had turned
    45 deg to starboard by the time it came within it: judged at 600 m the geometry is no longer head-on
    and the target got no role. Judged from where COLAV began avoiding it, it is head-on, acted for at
    once (no delay), and the 45 deg starboard turn counts."""
    own0 = track(0.0, 0.0, [(0.0, 0.0, 5.0)], 200.0)
    tgt = track(1400.0, 0.0, [(0.0, 180.0, 5.0)], 200.0)
    t_act = float(own0.t[np.nonzero(np.hypot(tgt.north - own0.north, tgt.east - own0.east) <= 900.0)[0][0]])
    own = track(0.0, 0.0, [(0.0, 0.0, 5.0), (t_act + DT, 45.0, 5.0), (t_act + 60.0, 0.0, 5.0)], 200.0)
    at_detection = score_encounter(own, tgt, clearance(own, tgt), P, windows=[(t_act, t_act + 60.0)])
    assert at_detection.role != "head-on"
    s = score_encounter(own, tgt, clearance(own, tgt), P, windows=[(t_act, t_act + 60.0)], acted_from_s=t_act)
    assert s.role == "head-on" and s.detect_t_s == pytest.approx(t_act)
    assert s.course_change_deg == pytest.approx(45.0) and s.p_delay < 0.01 and s.p_not_starboard == 0.0
    assert s.rule > 0.95


def test_a_small_starboard_turn_in_a_head_on_is_most_of_the_not_starboard_penalty():
    """p_nsb = 1 - (10/20)^4 for a 10 deg turn made at detection."""
    own0 = track(0.0, 0.0, [(0.0, 0.0, 5.0)], 200.0)
    tgt = track(1400.0, 0.0, [(0.0, 180.0, 5.0)], 200.0)
    t_detect = float(own0.t[np.nonzero(np.hypot(tgt.north - own0.north, tgt.east - own0.east) <= 600.0)[0][0]])
    own = track(0.0, 0.0, [(0.0, 0.0, 5.0), (t_detect + DT, 10.0, 5.0)], 200.0)
    s = score_encounter(own, tgt, clearance(own, tgt), P)
    assert s.p_not_starboard == pytest.approx(1.0 - 0.5 ** 4)
    p_chi = 0.5 * (1.0 - (10.0 / 30.0) ** 2)
    assert s.rule == pytest.approx(max(0.0, (1.0 - 0.6 * s.p_not_starboard - 0.2 * s.p_delay
                                            - s.p_starboard_passing) * (1.0 - p_chi)))


def test_a_small_late_turn_is_penalised_by_rule_8():
    """A 10 deg turn, when half the range to the CPA has gone: late and not readily apparent."""
    own0 = track(0.0, 0.0, [(0.0, 0.0, 5.0)], 200.0)
    tgt = track(1400.0, 10.0, [(0.0, 180.0, 5.0)], 200.0)
    rng0 = np.hypot(tgt.north - own0.north, tgt.east - own0.east)
    t_half = float(own0.t[np.nonzero(rng0 <= 300.0)[0][0]])
    own = track(0.0, 0.0, [(0.0, 0.0, 5.0), (t_half, 10.0, 5.0)], 200.0)
    s = score_encounter(own, tgt, clearance(own, tgt), P, role="give-way")
    # Minne's quadratic course penalty and a speed kept in full, both above 0.3: Woerner's product
    assert s.p_not_apparent == pytest.approx(0.5 * (1.0 - (10.0 / 30.0) ** 2) * 0.5)
    rng = np.hypot(tgt.north - own.north, tgt.east - own.east)
    r0, r_m, r_c = (rng[int(round(t / DT))] for t in (s.detect_t_s, s.manoeuvre_t_s, s.cpa_t_s))
    assert r0 == pytest.approx(600.0, abs=1.0)
    assert s.p_delay == pytest.approx((r0 - r_m) / (r0 - r_c))
    assert 0.4 < s.p_delay < 0.7
    assert s.rule8 == pytest.approx((1.0 - s.p_delay) * (1.0 - s.p_not_apparent))  # multiplicative


def test_a_readily_apparent_speed_reduction_clears_rule_8b_without_a_turn():
    own0 = track(0.0, 0.0, [(0.0, 0.0, 5.0)], 200.0)
    tgt = track(500.0, 500.0, [(0.0, 270.0, 5.0)], 200.0)
    t_detect = float(own0.t[np.nonzero(np.hypot(tgt.north - own0.north, tgt.east - own0.east) <= 600.0)[0][0]])
    slow = track(0.0, 0.0, [(0.0, 0.0, 5.0), (t_detect + 1.0, 0.0, 2.0)], 200.0)
    s = score_encounter(slow, tgt, clearance(slow, tgt), P)
    assert s.role == "give-way" and s.course_change_deg == 0.0 and s.p_not_apparent == 0.0
    half = track(0.0, 0.0, [(0.0, 0.0, 5.0), (t_detect + 1.0, 0.0, 4.0)], 200.0)  # a fifth off: not apparent
    h = score_encounter(half, tgt, clearance(half, tgt), P)
    assert h.p_not_apparent == pytest.approx(0.5 * 0.5 * ((0.8 - 0.5) / 0.5))


def test_give_way_passing_astern_keeps_clear_and_passing_ahead_is_penalised():
    # the target from starboard, heading west, on collision course at t = 100 s
    tgt = track(500.0, 500.0, [(0.0, 270.0, 5.0)], 250.0)
    # detection at 600 m (t = 15 s); turn hard to starboard soon after, pass astern
    astern = track(0.0, 0.0, [(0.0, 0.0, 5.0), (30.0, 90.0, 5.0), (130.0, 0.0, 5.0)], 250.0)
    s = score_encounter(astern, tgt, clearance(astern, tgt), P)
    assert s.role == "give-way" and s.p_ahead == 0.0 and not s.crossed_track_ahead and s.safety == pytest.approx(1.0)
    assert s.alpha_cpa_deg == pytest.approx(-90.0, abs=1.0)  # on the target's port beam
    assert s.p_not_apparent == 0.0 and s.rule == pytest.approx(s.safety * s.rule8)
    ahead = track(0.0, 0.0, [(0.0, 0.0, 5.0), (30.0, -60.0, 5.0), (90.0, 0.0, 5.0)], 250.0)  # to port, cuts ahead
    a = score_encounter(ahead, tgt, clearance(ahead, tgt), P)
    assert a.role == "give-way" and a.crossed_track_ahead and -25.0 < a.alpha_cpa_deg < 165.0 and a.p_ahead == 1.0
    assert a.rule == pytest.approx(max(0.0, a.safety * a.rule8 - 0.5))
    assert a.rule < s.rule


def test_stand_on_keeping_course_and_speed_scores_its_safety_and_an_early_port_turn_loses_r_max():
    # from port, on collision course; it gives way (turns to starboard) once within 500 m
    def target(own: Track) -> Track:
        base = track(800.0, -800.0, [(0.0, 90.0, 5.0)], 300.0)
        rng = np.hypot(base.north - own.north, base.east - own.east)
        t_turn = float(base.t[np.nonzero(rng <= 500.0)[0][0]])
        return track(800.0, -800.0, [(0.0, 90.0, 5.0), (t_turn, 150.0, 5.0)], 300.0)

    keep = track(0.0, 0.0, [(0.0, 0.0, 5.0)], 300.0)
    tgt = target(keep)
    s = score_encounter(keep, tgt, clearance(keep, tgt), P)
    assert s.role == "stand-on"
    assert s.p_course_change == 0.0 and s.p_speed_up == 1.0 and s.p_speed_down == 0.0
    assert s.rule == pytest.approx(s.safety)
    # turn 30 deg to port long before the act range (300 m): p_dchi = R_max (30 - 2) / (30 - 2)
    t_early = float(keep.t[np.nonzero(np.hypot(tgt.north - keep.north, tgt.east - keep.east) <= 560.0)[0][0]])
    port = track(0.0, 0.0, [(0.0, 0.0, 5.0), (t_early, -30.0, 5.0)], 300.0)
    p = score_encounter(port, tgt, clearance(port, tgt), P, role="stand-on")
    assert p.p_course_change == pytest.approx(0.5) and p.p_port_turn == 1.0
    assert p.rule == pytest.approx(max(0.0, p.safety - 0.5))
    # slow from 5 to 3 m/s early instead: p_dv,down = R_max 2 / 5, no speed-up
    slow = track(0.0, 0.0, [(0.0, 0.0, 5.0), (t_early, 0.0, 3.0)], 300.0)
    v = score_encounter(slow, tgt, clearance(slow, tgt), P, role="stand-on")
    assert v.p_speed_down == pytest.approx(0.5 * 2.0 / 5.0) and v.p_speed_up == 1.0
    assert v.rule == pytest.approx(max(0.0, v.safety - 0.2))


def test_overtaking_and_cutting_in_ahead_at_the_closest_point_is_passing_ahead():
    tgt = track(200.0, 0.0, [(0.0, 0.0, 2.0)], 300.0)
    # from astern: 30 deg to starboard at once, 72 m out, and on past the target, abeam at the CPA
    legs = [(0.0, 0.0, 6.0), (1.0, 30.0, 6.0), (25.0, 0.0, 6.0)]
    clean = track(0.0, 0.0, legs, 300.0)
    s = score_encounter(clean, tgt, clearance(clean, tgt), P)
    assert s.role == "overtaking" and s.p_ahead == 0.0 and s.safety_range == 1.0
    assert abs(s.alpha_cpa_deg) == pytest.approx(90.0, abs=1.0)
    # 30 m to starboard, then across the target's bow 20-25 m ahead of it: the CPA is the cut
    short = track(200.0, 0.0, [(0.0, 0.0, 2.0)], 120.0)
    cut = track(0.0, 30.0, [(0.0, 0.0, 6.0), (55.0, -60.0, 6.0), (70.0, 0.0, 6.0)], 120.0)
    c = score_encounter(cut, short, clearance(cut, short), P)
    assert c.role == "overtaking" and abs(c.alpha_cpa_deg) < 45.0 and c.p_ahead == 1.0
    assert c.rule == pytest.approx(max(0.0, c.safety * c.rule8 - 0.3))


def test_only_the_manoeuvres_made_for_this_target_count():
    """A planned 90 deg waypoint turn before COLAV started avoiding, then a 40 deg turn while avoiding this
    target (its window): the evaluator's way counts the waypoint turn; with the window only the 40."""
    tgt = track(600.0, 900.0, [(0.0, 270.0, 4.0)], 300.0)
    own = track(0.0, 0.0, [(0.0, 45.0, 5.0), (20.0, 0.0, 5.0), (60.0, 40.0, 5.0), (120.0, 0.0, 5.0)], 300.0)
    whole = score_encounter(own, tgt, clearance(own, tgt), P, role="give-way")
    mine = score_encounter(own, tgt, clearance(own, tgt), P, role="give-way", windows=[(55.0, 130.0)])
    assert mine.attributed and not whole.attributed
    assert mine.course_change_deg == pytest.approx(40.0)
    assert mine.manoeuvre_t_s == pytest.approx(60.0, abs=DT)
    assert abs(whole.course_change_deg) > 40.0
    # the same turn made while COLAV avoided another target: nothing was done for this one
    other = score_encounter(own, tgt, clearance(own, tgt), P, role="give-way", windows=[])
    assert other.manoeuvre_t_s is None and other.p_delay == 1.0 and other.rule == 0.0


def test_no_rule_applies_without_risk_of_collision():
    """A vessel from starboard whose straight-line closest approach at detection is 300 m (290 m clear,
    beyond the risk range of 250 m) is safety only; at 200 m it is a give-way encounter."""
    own = track(0.0, 0.0, [(0.0, 0.0, 5.0)], 250.0)
    for lead, role in ((300.0, "none"), (200.0, "give-way")):
        tgt = track(500.0 + lead * math.sqrt(2.0), 500.0, [(0.0, 270.0, 5.0)], 250.0)  # DCPA = lead
        s = score_encounter(own, tgt, clearance(own, tgt), P)
        assert s.role == role
    assert score_encounter(own, tgt, clearance(own, tgt), P.model_copy(update={"risk_range_m": 100.0})).role == "none"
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
    assert breaches(s.role, s.crossed_track_ahead, s.course_change_deg, None, P) == (False, False)
    assert breaches(a.role, a.crossed_track_ahead, a.course_change_deg, None, P) == (True, True)  # by the trajectory
    assert breaches(a.role, a.crossed_track_ahead, a.course_change_deg, "starboard", P) == (True, False)  # by the log
    assert breaches("head-on", None, 40.0, "port", P) == (False, True)
    assert breaches("stand-on", True, -40.0, "port", P) == (False, False)
    assert breaches("give-way", False, -(P.course_apparent_deg - 1.0), None, P) == (False, False)  # not apparent
