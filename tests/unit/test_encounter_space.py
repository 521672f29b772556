"""The wide encounter generator (services/studies/encounters.py, issue 34): it draws what the sectors
generator never did - course differences between 22.5 and 70 deg, DCPA beyond 20 m, static obstacles,
targets that turn onto their collision course late, waypoint turns, starts from rest - and puts every
target on the CPA it drew, checked against oracles of its own: the CPA (5.29)-(5.30) of straight motion,
the target's legs integrated, and the barycenter's route point from the guidance's own path generator
(algorithms.path, 6.51-6.60)."""

from __future__ import annotations

import math

import pytest

from usvcosim.contracts.campaign import Encounters
from usvcosim.services.algorithms.caa import Body, cpa, encounter_role
from usvcosim.services.algorithms.path import PathGenerator
from usvcosim.services.studies.encounters import LEAST_START_RANGE_M, ROLE_LEAD_S, ROUTE_RADIUS_M, draw

SPEC = Encounters(count=300, seed=11)
DRAWS = [draw(SPEC, i) for i in range(SPEC.count)]


def velocity(course_deg: float, speed: float) -> tuple[float, float]:
    c = math.radians(course_deg)
    return speed * math.cos(c), speed * math.sin(c)


def route_point(enc, t: float, h: float = 0.05) -> tuple[float, float, float]:
    """The path point at time t, sailing the encounter's route at its speed (PathGenerator, f_c = 1 / R_c)."""
    waypoints = [tuple(w) for w in enc.document()["mission"]["waypoints"]]
    path = PathGenerator(waypoints, ROUTE_RADIUS_M, 1.0 / ROUTE_RADIUS_M)
    for k in range(int(round(t / h))):
        p = path.sample()
        path.advance(enc.own_speed_mps, h, k * h, p.point)
    p = path.sample()
    return p.point[0], p.point[1], p.angle


def where(t, time_s: float) -> tuple[float, float, float, float]:
    """The target's position and velocity at time_s: its first leg until its manoeuvre, then the second."""
    if t.manoeuvre_at_s is None:
        vn, ve = velocity(t.course_deg, t.speed_mps)
        return t.north_m + vn * time_s, t.east_m + ve * time_s, vn, ve
    v1, v2 = velocity(t.start_course_deg, t.speed_mps), velocity(t.course_deg, t.speed_mps)
    t1 = min(time_s, t.manoeuvre_at_s)
    n, e = t.north_m + v1[0] * t1, t.east_m + v1[1] * t1
    t2 = max(0.0, time_s - t.manoeuvre_at_s)
    return n + v2[0] * t2, e + v2[1] * t2, *(v2 if time_s >= t.manoeuvre_at_s else v1)


def test_the_wide_generator_covers_what_the_sectors_generator_never_drew():
    assert DRAWS == [draw(SPEC, i) for i in range(SPEC.count)]  # a pure function of (seed, index)
    targets = [t for e in DRAWS for t in e.targets]
    dynamic = [t for t in targets if t.role != "static"]
    fine = [t for t in dynamic if 22.5 < abs(math.degrees(t.course_difference_rad)) < 70.0]
    assert {t.role for t in fine} >= {"give-way", "stand-on"}  # the crossings at a fine angle
    assert {t.role for t in dynamic} == set(SPEC.roles)
    for role in SPEC.roles:  # a uniform role draw: each within half and twice its share
        share = sum(t.role == role for t in dynamic) / len(dynamic)
        assert 0.5 / len(SPEC.roles) < share < 2.0 / len(SPEC.roles), role
    assert max(t.dcpa_m for t in targets) > 80.0 and min(t.dcpa_m for t in targets) < 5.0
    assert 0.05 < sum(t.role == "static" for t in targets) / len(targets) < 0.2  # static_share 0.1
    late = [t for t in targets if t.manoeuvre_at_s is not None]
    assert late and all(t.behaviour == "keep" for t in late)
    assert 0.05 < sum(bool(e.route_turn_deg) for e in DRAWS) / len(DRAWS) < 0.3  # turn_share 0.15
    assert 0.03 < sum(e.from_rest for e in DRAWS) / len(DRAWS) < 0.2  # from_rest_share 0.1
    assert {t.behaviour for t in dynamic} == {"keep", "colregs"}


def test_every_wide_target_is_on_the_cpa_it_drew():
    """Straight route, straight target: the CPA (5.29)-(5.30) of the start state. A target that turns late:
    its second leg's CPA from the moment it turns. A route that turns: the target's position at its TCPA is
    DCPA from the path generator's point then."""
    checked = {"straight": 0, "late": 0, "route turn": 0}
    for enc in DRAWS:
        u = enc.own_speed_mps
        for t in enc.targets:
            if enc.route_turn_deg:
                if checked["route turn"] >= 12:
                    continue
                n, e, _ = route_point(enc, t.tcpa_s)
                tn, te, *_ = where(t, t.tcpa_s)
                # the target's least distance is across the relative velocity: at the TCPA it is DCPA off; the
                # path's arc ends within its switching window (0.5 deg of R_c, 6.60) and one step of the tangent
                tol = ROUTE_RADIUS_M * math.radians(0.5) + 2 * u * 0.05
                assert math.hypot(tn - n, te - e) == pytest.approx(t.dcpa_m, abs=tol), (enc.name, t)
                checked["route turn"] += 1
                continue
            t0 = t.manoeuvre_at_s or 0.0
            n0, e0, vn, ve = where(t, t0 + 1e-9)
            own = Body(u * t0, 0.0, u, 0.0, 25.0)
            t_cpa, d_cpa = cpa(own, Body(n0, e0, vn, ve, 5.0))
            if t.role == "static":
                assert (t.speed_mps, abs(e0), n0) == (0.0, pytest.approx(t.dcpa_m, abs=1e-3),
                                                      pytest.approx(u * t.tcpa_s, abs=1e-3))
                continue
            assert t0 + t_cpa == pytest.approx(t.tcpa_s, rel=1e-6) and d_cpa == pytest.approx(t.dcpa_m, abs=1e-3)
            checked["late" if t.manoeuvre_at_s is not None else "straight"] += 1
    assert min(checked.values()) >= 10, checked


def test_a_wide_targets_role_is_the_geometry_colav_sees_before_its_cpa():
    """The drawn role is what caa.encounter_role says 60 s before the CPA (a straight route; the sectors'
    roles were the course difference alone), without rule 14(c)'s doubt: the draws stay those of before."""
    for enc in DRAWS:
        if enc.route_turn_deg:
            continue
        u = enc.own_speed_mps
        for t in enc.targets:
            if t.role == "static":
                continue
            t_r = max(t.tcpa_s - ROLE_LEAD_S, 0.0, t.manoeuvre_at_s or 0.0)
            n, e, vn, ve = where(t, t_r + 1e-9)
            own, target = Body(u * t_r, 0.0, u, 0.0, 25.0), Body(n, e, vn, ve, 5.0)
            assert encounter_role(own, target, 0.2, u, in_doubt=False) == t.role


def test_no_wide_target_starts_alongside_the_formation():
    """Every dynamic target starts at least LEAST_START_RANGE_M from the barycenter; 203 of seed 42 began 34 m
    off (from rest, touched at 4.4 s) and is now drawn again, the encounters that never came near unchanged."""
    for enc in DRAWS:
        for t in enc.targets:
            if t.role != "static":
                assert math.hypot(t.north_m, t.east_m) >= LEAST_START_RANGE_M, (enc.name, t)
    wide = Encounters(count=1000, seed=42)
    assert min(math.hypot(t.north_m, t.east_m) for t in draw(wide, 203).targets if t.role != "static") >= 100.0
    assert draw(wide, 376).targets[1].course_deg == pytest.approx(184.3, abs=0.05)  # an encounter kept as it was


def test_the_wide_scenarios_are_valid_and_say_what_was_drawn():
    enc = next(e for e in DRAWS if e.route_turn_deg and e.from_rest and any(
        t.manoeuvre_at_s is not None for t in e.targets))
    s = enc.scenario()
    assert len(s.mission.waypoints) == 3 and all(v.surge_mps == 0.0 for v in s.vessels)
    turned = [o for o, t in zip(s.obstacles, enc.targets, strict=True) if t.manoeuvre_at_s is not None]
    assert turned and all(len(o.manoeuvres) == 1 for o in turned)
    assert s.simulation.duration_s == pytest.approx(enc.duration_s, abs=0.05)


def test_a_role_the_speeds_cannot_give_is_refused_by_name():
    from usvcosim.contracts.campaign import Campaign
    from usvcosim.services.studies.expand import CampaignInputError, expand

    # at 0.5 m/s, a target slow enough to be overtaken has no relative speed of 1 m/s
    c = Campaign.model_validate({"name": "x", "encounters": {"count": 1, "roles": ["overtaking"],
                                                             "own_speed_mps": [0.5, 0.5]}})
    with pytest.raises(CampaignInputError, match="encounters: no overtaking target"):
        expand(c, __import__("pathlib").Path("."))
