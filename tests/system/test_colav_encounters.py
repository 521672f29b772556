"""COLAV over whole runs outside the thesis suite (every core in one process; distributed == in-process
is proven elsewhere): the cases found when the formation was tried as a new user would, each as it
was reported, and a batch of seeded random encounters."""

from __future__ import annotations

import math
import multiprocessing as mp
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from usvcosim.contracts.campaign import Encounters
from usvcosim.contracts.scenario_file import validate_scenario
from usvcosim.services.algorithms.formation_body import point_segment_distance
from usvcosim.services.results.timeseries import read_timeseries
from usvcosim.services.runtime.runner import run_scenario
from usvcosim.services.studies.encounters import draw, start_of

#: The clearance the campaign goal asks of every encounter's 5th percentile (issue: p05 >= 40 m).
CLEARANCE_GOAL_M = 40.0


def formation(u0: float = 5.0) -> list[dict]:
    return [{"name": "odin", "north_m": 0.0, "east_m": -20.0, "heading_deg": 0.0, "surge_mps": u0},
            {"name": "frigg", "north_m": 0.0, "east_m": 20.0, "heading_deg": 0.0, "surge_mps": u0}]


def north_route(duration_s: float, obstacles: list[dict], u0: float = 5.0, **extra) -> dict:
    return {"name": "case", "simulation": {"duration_s": duration_s},
            "mission": {"waypoints": [[0.0, 0.0], [3200.0, 0.0]], "speed_mps": 5.0},
            "vessels": formation(u0), "obstacles": obstacles, **extra}


def run(doc: dict, out: Path):
    result = run_scenario(validate_scenario(doc), out, in_process=True, plots=False)
    assert result.summary.completed
    return result.summary, read_timeseries(out / "timeseries.csv")


def test_same_track_overtaking_from_rest_turns_and_clears_the_sweep(tmp_path):
    """Reported: route north, formation at rest on it, a 3 m/s target 300 m ahead on the same course -
    CA mode on, overtaking, port, but the path never turned and the target went through the sweep."""
    s, d = run(north_route(400.0, [{"name": "target", "north_m": 300.0, "east_m": 0.0, "course_deg": 0.0,
                                   "speed_mps": 3.0}], u0=0.0), tmp_path)
    o = s.obstacles["target"]
    assert o.colregs == "overtaking" and o.turn == "port"
    assert np.nanmin(d["path_angle_rad"]) < -math.radians(10.0)  # the path turned to port
    assert s.collision is False and o.min_clearance_m > 0.0


def test_a_target_between_the_hulls_is_a_collision_with_the_sweep(tmp_path):
    """Without COLAV (autopilot plans, no mission) a target crossing between Odin and Frigg touches no
    hull but the sweep: `collision` says so, and which part."""
    doc = {"name": "sweep", "simulation": {"duration_s": 80.0},
           "vessels": [{**v, "plan": [{"at_s": 0.0, "heading_deg": 0.0, "speed_mps": 5.0}]} for v in formation()],
           "obstacles": [{"name": "x", "north_m": 200.0, "east_m": -200.0, "course_deg": 90.0, "speed_mps": 5.0}]}
    s, _ = run(doc, tmp_path)
    o = s.obstacles["x"]
    assert o.min_distance_vessel_m > 5.0 + 5.0  # it touches neither hull ...
    assert s.collision is True and o.min_clearance_m < 0.0 and o.nearest_part == "sweep:odin-frigg"


@pytest.mark.parametrize(("sweep", "touched"), [("segment", False), ("towed", True)])
def test_a_target_crossing_astern_touches_a_towed_sweep_and_not_the_segment(tmp_path, sweep, touched):
    """Issue 34 item 7: without COLAV, a 15 m/s target crosses 18-32 m astern of Odin and Frigg (25 m astern of
    their line's middle): clear of the hulls and of the segment between them, but through the U of the sweep
    towed behind them (40 m deep by default: its middle 45 m astern of the centres)."""
    doc = {"name": "astern", "simulation": {"duration_s": 80.0}, "formation": {"sweep": sweep},
           "vessels": [{**v, "plan": [{"at_s": 0.0, "heading_deg": 0.0, "speed_mps": 5.0}]} for v in formation()],
           "obstacles": [{"name": "x", "north_m": 175.0, "east_m": -600.0, "course_deg": 90.0, "speed_mps": 15.0}]}
    s, _ = run(doc, tmp_path)
    o = s.obstacles["x"]
    assert o.min_distance_vessel_m > 5.0 + 5.0  # it touches neither hull
    assert s.collision is touched and (o.min_clearance_m < 0.0) is touched
    if touched:
        assert o.nearest_part == "sweep:odin-frigg"


@pytest.mark.parametrize("north_m", [300.0, 301.3, 302.6])
def test_a_small_fast_target_through_the_sweep_between_two_rows_is_a_collision(tmp_path, north_m):
    """A 0.5 m target meets the formation head-on at 17 m/s with step_s = 0.5 (8.5 m a step) and crosses
    the sweep between two rows: every row had it clear (1.1-2.9 m), and the run said no collision. The
    clearance is now the least over each step: its centre was on the sweep."""
    doc = {"name": "dart", "simulation": {"duration_s": 40.0, "step_s": 0.5},
           "vessels": [{**v, "plan": [{"at_s": 0.0, "heading_deg": 0.0, "speed_mps": 5.0}]} for v in formation()],
           "obstacles": [{"name": "x", "north_m": north_m, "east_m": 0.0, "course_deg": 180.0, "speed_mps": 12.0,
                          "radius_m": 0.5}]}
    s, d = run(doc, tmp_path)
    rows = [point_segment_distance((d["x_north_m"][k], d["x_east_m"][k]), (d["odin_north_m"][k], d["odin_east_m"][k]),
                                   (d["frigg_north_m"][k], d["frigg_east_m"][k])) for k in range(len(d["t_s"]))]
    assert min(rows) > 0.5  # no row had it touching the sweep
    assert s.collision is True and s.collisions[0].part == "sweep:odin-frigg"
    assert s.obstacles["x"].min_clearance_m == pytest.approx(-0.5, abs=1e-6)
    assert [c.part for c in s.collisions] == ["sweep:odin-frigg"]
    s_none, _ = run({**doc, "formation": {"sweep": "none"}}, tmp_path / "none")
    assert s_none.collision is False  # ... which is what the old centre-distance check saw


@pytest.mark.parametrize("behaviour", ["keep", "colregs"])
def test_stand_on_with_a_target_that_gives_way_or_not(tmp_path, behaviour):
    """Crossing from port: a target that gives way passes astern while the formation keeps course and
    speed (rule 17(a)(i)); one that does not makes the formation act in time (rule 17(a)(ii))."""
    s, d = run(north_route(300.0, [{"name": "x", "north_m": 550.0, "east_m": -330.0, "course_deg": 90.0,
                                   "speed_mps": 3.0, "behaviour": behaviour}]), tmp_path)
    o = s.obstacles["x"]
    assert o.min_clearance_m >= CLEARANCE_GOAL_M
    if behaviour == "colregs":  # it gave way early: never on collision course within reach, or stood on for
        assert o.colregs in (None, "stand-on") and not o.critical_mode
        assert np.nanmax(np.abs(d["cross_track_error_m"])) < 1.0  # the formation kept to its route
    else:
        assert o.colregs == "stand-on" and o.critical_mode


def test_the_logged_avoidance_course_is_the_course_followed(tmp_path):
    """avoidance_course_rad is what the path follows on its straight avoidance segment, not the moving
    cone edge."""
    s, d = run(north_route(300.0, [{"name": "x", "north_m": 500.0, "east_m": 300.0, "course_deg": 270.0,
                                   "speed_mps": 3.0}]), tmp_path)
    assert s.obstacles["x"].colregs == "give-way"
    ca = np.nan_to_num(d["ca_mode"]) > 0
    on_segment = np.abs(d["path_angle_rad"]) > 1e-9  # off the route (north), not turning
    steady = ca & on_segment & (np.abs(np.diff(d["path_angle_rad"], prepend=np.nan)) == 0.0)
    assert steady.sum() > 100
    assert np.allclose(d["avoidance_course_rad"][steady], d["path_angle_rad"][steady], atol=1e-12)


SPEC = Encounters(count=24, seed=2026, targets=(1, 1), give_way_share=0.5, generator="sectors",
                  dcpa_m=(0.0, 20.0))


@pytest.mark.parametrize("course_deg", [180.0, 210.0])
def test_no_ca_episode_against_a_faster_target_lasts_less_than_a_second(tmp_path, course_deg):
    """A 9 m/s target (the formation sails 5) head-on and crossing from starboard at 30 deg: an episode begins
    on collision course within reach and holds at least until the CPA time it found (5.29), more than a
    second. Once the target was past and drawing away, its compensated interval (5.10) still held the
    formation's LOS course back to the route while nothing led into its cone: CA mode was entered when the
    re-entry delay ran out and left the next step (episodes of 0.1 s, turn and role logged; issue 34 item 4)."""
    c = math.radians(course_deg)
    n, e = start_of(5.0, c, 9.0, 70.0, 0.0)
    s, _ = run(north_route(200.0, [{"name": "fast", "north_m": n, "east_m": e, "course_deg": course_deg,
                                    "speed_mps": 9.0}], output={"mcap": False}), tmp_path)
    episodes = s.obstacles["fast"].ca_intervals_s
    assert episodes, "no CA mode at all: the encounter is not one"
    assert all(b - a >= 1.0 for a, b in episodes), f"CA episodes of less than a second: {episodes}"


def test_a_head_on_vessel_met_during_a_waypoint_turn_is_met_head_on(tmp_path):
    """Issue 34 item 5: the route turns from north to west at (600, 0); a 3 m/s vessel sails east along the
    west leg. Met mid-turn (heading ~ -45 deg) it was classed stand-on by the instantaneous course (a course
    difference of 135 deg) and the mid-turn heading was held: the formation ran ~190 m past its new leg.
    Judged on the leg turned onto it is head-on: a starboard turn (rule 14)."""
    s, _ = run(north_route(300.0, [{"name": "h", "north_m": 600.0, "east_m": -700.0, "course_deg": 90.0,
                                     "speed_mps": 3.0}], output={"mcap": False}) | {
        "mission": {"waypoints": [[0.0, 0.0], [600.0, 0.0], [600.0, -1500.0]], "speed_mps": 5.0}}, tmp_path)
    o = s.obstacles["h"]
    assert (o.colregs, o.turn) == ("head-on", "starboard"), o
    assert s.collision is False and o.min_clearance_m > 0.0


def _summary_of(args: tuple[Encounters, int, Path]):
    """One encounter run (in a worker process of its own), its summary."""
    spec, index, out = args
    return run(draw(spec, index).document(), out)[0]


def side_by_side(spec: Encounters, indices: list[int], tmp_path_factory, prefix: str) -> list:
    """The summaries of encounters `indices` of `spec`: independent runs, one worker process per core."""
    jobs = [(spec, index, tmp_path_factory.mktemp(f"{prefix}{index}")) for index in indices]
    with ProcessPoolExecutor(max_workers=min(4, os.cpu_count() or 1), mp_context=mp.get_context("spawn")) as pool:
        return list(pool.map(_summary_of, jobs))


@pytest.fixture(scope="module")
def batch(tmp_path_factory) -> list[tuple]:
    """Every role, own and target speeds, DCPA near zero; half the targets give way, half do not."""
    indices = list(range(SPEC.count))
    summaries = side_by_side(SPEC, indices, tmp_path_factory, "enc")
    return [(draw(SPEC, index), s) for index, s in zip(indices, summaries, strict=True)]


def test_random_single_target_encounters_touch_no_hull_or_sweep(batch):
    clearances = [s.obstacles["t0"].min_clearance_m for _, s in batch]
    assert [s.collision for _, s in batch] == [False] * SPEC.count, clearances
    assert np.percentile(clearances, 5) >= CLEARANCE_GOAL_M


def test_random_single_target_encounters_are_met_by_the_rules(batch):
    """The role is the drawn one, or head-on for a crossing vessel met nearly end on (rule 14(c): in doubt,
    head-on; each within 30 deg of the other's bow needs a course difference above 120 deg), and the
    formation turns the way the rules say (critical mode aside)."""
    for enc, s in batch:
        [target] = enc.targets
        o = s.obstacles["t0"]
        if o.colregs is None:  # never on collision course once within reach: it had given way early
            assert target.behaviour == "colregs", target
            continue
        in_doubt = target.role in ("give-way", "stand-on") and abs(target.course_difference_rad) > math.radians(120.0)
        assert o.colregs == target.role or (in_doubt and o.colregs == "head-on"), (target, o)
        if o.colregs in ("head-on", "give-way") and not o.critical_mode:
            assert o.turn == "starboard", (target, o)
        if o.colregs in ("stand-on", "overtaken") and not o.critical_mode:
            assert o.turn == "none", (target, o)
    assert {enc.targets[0].role for enc, _ in batch} == {"head-on", "give-way", "stand-on", "overtaking", "overtaken"}


#: Encounters of the seed-42 campaign of 1,000 (README, "Across the encounter space") in which a target
#: touched a hull or the sweep before this round's multi-target fixes, one per way it went wrong:
#: 174 - overtaking a slow target round to port, a vessel crossing from port joined and the turn went on
#: to port into its path (rule 17(c)); 311 - a give-way target nearly as fast as the formation: while
#: turning, the route cleared on the far side of its cone and the formation turned back across its bow;
#: 316, 820 - overtaken by two targets faster than the formation: no course clears the critical cones and
#: the search went on round the circle, commanding turns through the reverse course; 240 - the same, then
#: a head-on target met while the formation looped; 617 - overtaken by a faster target with a head-on one
#: ahead, critical mode took the nearer way, to port, towards the head-on target; 954 - critical mode for a
#: slow overtaken target turned to port, towards a vessel crossing from port that gave way to starboard
#: (rule 17(c)); 575 - COLAV moved the avoidance angle back while the entry circle turned, and the path's
#: circle went on round until it met the angle again: a full loop, into a head-on target; 999 (found
#: later) - a faster target that gives way by the rules, overtaking from the starboard quarter, held its
#: give-way course unchecked while the formation turned to port for two crossing targets, which made it a
#: collision course (rule 8(d)).
CAMPAIGN_HITS = (174, 240, 311, 316, 575, 617, 820, 954, 999)


#: Encounters of the same 1,000 that the rule 13(b) role (a vessel crossing from the starboard bow at a fine
#: angle is given way to, issue 34) first made worse, one per way: 1 - overtaking a slow target round to port,
#: a vessel crossing from starboard joined and the turn went to starboard between the two, then critical mode
#: took a starboard turn round to the reverse course through both (a hit, -9.1 m; the sectors role passed
#: 129 m); 170 - the same join with two crossing vessels, the starboard way predicted to pass 18.6 m off.
#: Now a join turns to starboard only where the predicted motion keeps the cpa margin (or more than going on),
#: and critical mode takes starboard for a crossing vessel only within 90 deg (rule 2) and where its predicted
#: motion keeps the cpa margin or as much as port. And the stand-on watch (rule 17(a)(ii)) first made these
#: worse: 161 - critical mode found late took starboard for a crossing vessel with 5.6 m predicted (a hit,
#: -7.6 m); 198 - a vessel from the port bow closing at 8.8 m/s, watched 15 s after it was found by its CPA
#: time, passed 18 m off (acting at once: 68.7 m); now the watch ends when the CPA is nearer than a 90 deg turn.
RULE_13B_CASES = {1: 0.0, 161: 0.0, 170: 50.0, 198: 50.0}  # index: the clearance it must keep (no hit; the
# score's safe range where the rules and the room allow it)

HIT_SPEC = Encounters(count=1000, seed=42, generator="sectors", dcpa_m=(0.0, 20.0))  # the generator then


@pytest.fixture(scope="module")
def hits(tmp_path_factory) -> dict[int, object]:
    """The encounters that hit, run side by side (independent runs: one worker process per core)."""
    indices = [*CAMPAIGN_HITS, *RULE_13B_CASES]
    return dict(zip(indices, side_by_side(HIT_SPEC, indices, tmp_path_factory, "hit"), strict=True))


@pytest.mark.parametrize("index", CAMPAIGN_HITS)
def test_the_campaign_encounters_that_hit_now_touch_no_hull_or_sweep(hits, index):
    s = hits[index]
    assert s.collision is False, {n: o.min_clearance_m for n, o in s.obstacles.items()}
    assert all(o.min_clearance_m > 0.0 for o in s.obstacles.values())


@pytest.mark.parametrize("index", RULE_13B_CASES)
def test_a_crossing_vessel_that_joins_a_port_turn_round_an_overtaken_one_is_not_met_by_a_turn_between_them(hits, index):
    s = hits[index]
    assert s.collision is False
    assert min(o.min_clearance_m for o in s.obstacles.values()) > RULE_13B_CASES[index]


#: Hits of the wide generator's seed-42 thousand (docs/colav.md, "The encounter space") that are fixed:
#: 80 - a vessel crossing from port 93 m off put the stand-on formation into critical mode, which turned it to
#: starboard, into the track of that vessel as it then gave way by the rules (-4.9 m); 213 - from rest, a
#: head-on vessel and a faster one from the starboard quarter, both late turners: in critical mode the course
#: was sought again from the route every step of the entry turn and flipped between -45, 46, 126 and 175 deg
#: as the gap between their cones opened and closed; the formation, still turning, met the faster one (-8.4 m).
#: 376: overtaking a slow vessel, with a faster one overtaking from the starboard quarter that turned late
#: (both on the starboard side) and a head-on one: the critical course held to starboard led into the late
#: turner's cone, and the next free course on that side ran along the slow vessel's critical cone edge and
#: touched it (-4.8 m); port, free and predicted clear, was not looked at again. 556: three targets, two of
#: them late turners (one overtaking from the port quarter at 7.4 m/s, one crossing): the critical course held
#: to port was pushed on between them (-5.0 and -5.4 m); now it goes over to starboard once (41.8 m). 299: two
#: late turners; the held critical course went over to port 3.4 s before a vessel overtaking from the starboard
#: beam turned onto the formation's course, predicted on its old course (-6.7 m); met early, as a vessel to
#: give way to (rule 16), the other one left more room (58.6 m). 69: two vessels overtaking from either quarter
#: and a late turner ahead; a stand-on formation that acts inside the safe range went critical 294 m from the
#: turner, held its own course as the way out, and turned only as it came within 50 m (-5.0 m); critical mode
#: now waits for a way out that is an action (34.2 m). 133 (not a hit; fixed for rule 8(e)): from rest, a vessel
#: 17 deg abaft the starboard beam at 6 m/s, given way to by a 120 deg turn into its path (8.6 m, critical).
WIDE_HITS = (69, 80, 133, 213, 299, 376, 556)


@pytest.fixture(scope="module")
def wide_hits(tmp_path_factory) -> dict[int, object]:
    return dict(zip(WIDE_HITS, side_by_side(Encounters(count=1000, seed=42), list(WIDE_HITS), tmp_path_factory,
                                            "wide"), strict=True))


@pytest.mark.parametrize("index", WIDE_HITS)
def test_the_wide_generators_hits_that_are_fixed_touch_no_hull_or_sweep(wide_hits, index):
    s = wide_hits[index]
    assert s.collision is False, {n: o.min_clearance_m for n, o in s.obstacles.items()}
    assert all(o.min_clearance_m > 0.0 for o in s.obstacles.values())


def test_a_faster_vessel_from_abaft_the_beam_is_let_pass_ahead_at_the_lower_speed(wide_hits):
    """Wide 133 (rule 8(e)): the course held at slow_down_mps, the vessel given way to passes ahead and clear
    of the safe range (the score's r_min, 50 m), without critical mode."""
    t0 = wide_hits[133].obstacles["t0"]
    assert t0.colregs == "give-way" and t0.turn == "none" and t0.critical_mode is False
    assert t0.min_clearance_m >= 50.0
