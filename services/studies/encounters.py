"""A seeded generator of random encounters: one to three targets put at a chosen time to the closest
point of approach (TCPA) and distance at it (DCPA), some of them giving way by the rules, others not.
Encounter i of seed s is a pure function of (s, i): the same campaign draws the same encounters on any
machine and in any order.

Each target is placed backwards from its CPA: its position at t_CPA is the barycenter's then plus the
DCPA across the relative velocity, and its start is that point minus its velocity times t_CPA (minus
each leg's velocity times the leg's time, for a target that manoeuvres). Two generators
(`[encounters] generator`, docs/campaigns.md documents each draw's distribution):

* "wide" (the default) covers the encounter space: each dynamic target's role uniform over `roles`,
  then its course difference (5.17) uniform over the whole circle and its speed uniform over
  `target_speed_mps` (for overtaking and overtaken the sectors generator's ranges), drawn again until
  the geometry 60 s before the CPA is of that role (caa.encounter_role, the role COLAV acts by, but
  without rule 14(c)'s doubt: a stand-on or give-way draw may be a vessel COLAV takes for head-on), the
  relative speed is at least 1 m/s and the start at least 100 m from the barycenter - so within a
  role every course difference it can have is drawn, the fine crossing angles included; a share of
  static obstacles on the route, of targets that turn onto their collision course late (a `keep`
  target's one manoeuvre), of routes with a waypoint turn before the CPA (the barycenter's point then
  on the inscribed circle R_c, 6.58), and of formations that start from rest.
* "sectors", the generator of before: the formation on a straight route north from speed U, the course
  difference drawn from the role's sector (5.18-5.24) and its speed from the role's range (slower to be
  overtaken, faster to overtake). It never drew course differences between 22.5 and 70 deg; a campaign
  of `generator = "sectors"`, `dcpa_m = [0, 20]` draws the encounters of before, one for one.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from usvcosim.contracts.campaign import ENCOUNTER_ROLES, Encounters
from usvcosim.contracts.scenario import Scenario, Trajectory
from usvcosim.contracts.scenario_file import validate_scenario
from usvcosim.services.algorithms.angles import wrap_pi
from usvcosim.services.algorithms.caa import ABAFT, HEAD_ON, Body, encounter_role

#: The barycenter's route radius (Trajectory.inscribed_radius_m's default): the wide generator's route turns.
ROUTE_RADIUS_M = Trajectory().inscribed_radius_m
#: The role of a wide draw is the geometry this long before its CPA (or at the start, or at its manoeuvre).
ROLE_LEAD_S = 60.0
LEAST_RELATIVE_SPEED_MPS = 1.0
#: A wide draw's dynamic target starts at least this far from the barycenter. Nearer, it starts alongside (a
#: give-way target at about the formation's speed with a long TCPA: 203 of seed 42 began 34 m off, the
#: formation at rest, and touched at 4.4 s), which no COLAV can be judged by; twice the formation's width.
LEAST_START_RANGE_M = 100.0
MAX_TRIES = 5000


#: Course difference own - target (5.17) per role, radians: (low, high), drawn inside the classifier's own
#: sectors (algorithms.caa: HEAD_ON, ABAFT), 0.05 rad clear of their borders.
ROLE_SECTORS: dict[str, tuple[float, float]] = {
    "head-on": (HEAD_ON, math.pi),  # (5.18), either sign
    "give-way": (ABAFT + 0.05, HEAD_ON - 0.05),  # (5.20): target crossing from starboard
    "stand-on": (-(HEAD_ON - 0.05), -(ABAFT + 0.05)),  # (5.22): from port
    "overtaking": (-math.pi / 8, math.pi / 8),  # (5.24), the formation faster
    "overtaken": (-math.pi / 8, math.pi / 8),  # (5.24), the target faster
}
ROLES = tuple(ROLE_SECTORS)
if ROLES != ENCOUNTER_ROLES:  # checked on import (an `assert` would vanish under python -O)
    raise RuntimeError("encounters: the campaign contract must name the generator's roles, in the same order")


@dataclass(frozen=True)
class Target:
    role: str
    course_difference_rad: float
    speed_mps: float
    tcpa_s: float
    dcpa_m: float
    behaviour: str
    north_m: float
    east_m: float
    course_deg: float
    relative_bearing_deg: float  # of the target from the barycenter at t = 0, relative to the route
    manoeuvre_at_s: float | None = None  # wide: a `keep` target that turns onto its collision course then
    start_course_deg: float | None = None  # ... from this course


@dataclass(frozen=True)
class Encounter:
    name: str
    index: int
    own_speed_mps: float
    targets: tuple[Target, ...]
    duration_s: float
    label: str = "random encounter"
    route_turn_deg: float = 0.0  # wide: the route turns by this (+ starboard) at `turn_north_m` north
    turn_north_m: float = 0.0
    from_rest: bool = False  # wide: the vessels start at rest

    def document(self, base: dict[str, Any] | None = None) -> dict[str, Any]:
        """The scenario as a TOML-like document."""
        u = self.own_speed_mps
        route_end = u * self.duration_s + 2000.0
        waypoints = [[0.0, 0.0], [route_end, 0.0]]
        if self.route_turn_deg:
            c = math.radians(self.route_turn_deg)
            waypoints = [[0.0, 0.0], [round(self.turn_north_m, 3), 0.0],
                         [round(self.turn_north_m + route_end * math.cos(c), 3), round(route_end * math.sin(c), 3)]]
        surge = 0.0 if self.from_rest else u
        doc: dict[str, Any] = {
            "name": self.name,
            "description": f"{self.label}: " + ", ".join(
                f"{t.role} ({t.behaviour}, {t.speed_mps:.1f} m/s, TCPA {t.tcpa_s:.0f} s)" for t in self.targets),
            "simulation": {"duration_s": round(self.duration_s, 1), "step_s": 0.1},
            "mission": {"waypoints": waypoints, "speed_mps": u},
            "vessels": [{"name": "odin", "north_m": 0.0, "east_m": -20.0, "heading_deg": 0.0, "surge_mps": surge},
                        {"name": "frigg", "north_m": 0.0, "east_m": 20.0, "heading_deg": 0.0, "surge_mps": surge}],
            "obstacles": [_obstacle(i, t) for i, t in enumerate(self.targets)],
        }
        for key, value in (base or {}).items():
            if isinstance(value, dict) and isinstance(doc.get(key), dict):
                doc[key] = {**doc[key], **value}
            else:
                doc[key] = value
        return doc

    def scenario(self, base: dict[str, Any] | None = None) -> Scenario:
        return validate_scenario(self.document(base), f"encounter {self.name}")


def _obstacle(i: int, t: Target) -> dict[str, Any]:
    o: dict[str, Any] = {"name": f"t{i}", "north_m": round(t.north_m, 3), "east_m": round(t.east_m, 3),
                         "course_deg": round(t.course_deg, 4), "speed_mps": round(t.speed_mps, 3), "radius_m": 5.0,
                         "behaviour": t.behaviour}
    if t.manoeuvre_at_s is not None and t.start_course_deg is not None:
        o["course_deg"] = round(t.start_course_deg, 4)
        o["manoeuvres"] = [{"at_s": round(t.manoeuvre_at_s, 3), "course_deg": round(t.course_deg, 4)}]
    return o


def start_of(own_speed: float, course: float, speed: float, tcpa: float, dcpa: float) -> tuple[float, float]:
    """Where a target of this course [rad] and speed starts so that, the barycenter sailing north from the
    origin at own_speed, its closest approach is dcpa (signed, across the relative velocity) at tcpa."""
    vn, ve = speed * math.cos(course), speed * math.sin(course)
    rn, re = vn - own_speed, ve
    rel = math.hypot(rn, re)
    across = (-re / rel, rn / rel) if rel > 1e-9 else (0.0, 1.0)
    cn, ce = own_speed * tcpa + dcpa * across[0], dcpa * across[1]
    return cn - vn * tcpa, ce - ve * tcpa


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(bounds[0], bounds[1])) if bounds[1] > bounds[0] else float(bounds[0])


def draw(spec: Encounters, index: int) -> Encounter:
    """Encounter `index` of `spec` (a pure function of spec.seed and index)."""
    return _draw_sectors(spec, index) if spec.generator == "sectors" else _draw_wide(spec, index)


@dataclass(frozen=True)
class Route:
    """The barycenter's route of a wide draw: north from the origin, then (turn != 0) at `corner_m` north a
    turn by `turn` rad onto a second leg, cut by the inscribed circle of radius `radius` (6.58-6.60): the
    point and course at arc length s."""

    turn: float = 0.0
    corner_m: float = 0.0
    radius: float = ROUTE_RADIUS_M

    def at(self, s: float) -> tuple[float, float, float]:
        """(north, east, course) at arc length s from the origin."""
        if self.turn == 0.0:
            return s, 0.0, 0.0
        cut = self.radius * math.tan(abs(self.turn) / 2.0)  # the circle's tangent points, from the corner
        first = self.corner_m - cut
        if s <= first:
            return s, 0.0, 0.0
        arc = self.radius * abs(self.turn)
        side = 1.0 if self.turn > 0.0 else -1.0  # + starboard: the centre east of the first leg
        if s <= first + arc:
            a = (s - first) / self.radius  # turned so far
            return first + self.radius * math.sin(a), side * self.radius * (1.0 - math.cos(a)), side * a
        rest = s - first - arc
        n, e = self.corner_m + cut * math.cos(self.turn), cut * math.sin(self.turn)
        return n + rest * math.cos(self.turn), e + rest * math.sin(self.turn), self.turn


def _speeds(role: str, u: float, bounds: tuple[float, float]) -> tuple[float, float]:
    """A target's speed range: `target_speed_mps`, but at most 70 % of U for one the formation overtakes (it
    must be faster) and at least 1 m/s faster than U for one that overtakes it."""
    if role == "overtaking":
        return min(bounds[0], 0.3 * u), 0.7 * u
    if role == "overtaken":
        return u + 1.0, max(bounds[1], u + 2.5)
    return bounds


def _draw_wide(spec: Encounters, index: int) -> Encounter:
    """The "wide" generator (module docstring): every course difference, static obstacles, late turners,
    waypoint turns, starts from rest."""
    rng = np.random.default_rng([spec.seed, index, 0x31DE])
    u = _uniform(rng, spec.own_speed_mps)
    n_targets = int(rng.integers(spec.targets[0], spec.targets[1] + 1))
    first_tcpa = _uniform(rng, spec.tcpa_s)
    route = Route()
    if rng.random() < spec.turn_share:  # the corner between 60 % of the first CPA's distance and just past it
        turn = math.radians(_uniform(rng, (30.0, 100.0))) * (1.0 if rng.random() < 0.5 else -1.0)
        route = Route(turn, _uniform(rng, (0.6, 1.1)) * u * first_tcpa)
    from_rest = bool(rng.random() < spec.from_rest_share)
    targets = []
    for j in range(n_targets):
        tcpa = first_tcpa if j == 0 else first_tcpa + _uniform(rng, (-spec.stagger_s, spec.stagger_s))
        tcpa = max(tcpa, 30.0)
        dcpa = _uniform(rng, spec.dcpa_m) * (1.0 if rng.random() < 0.5 else -1.0)
        n_c, e_c, own_course = route.at(u * tcpa)
        if rng.random() < spec.static_share:  # on the route, dcpa across it
            north, east = n_c - dcpa * math.sin(own_course), e_c + dcpa * math.cos(own_course)
            targets.append(Target("static", 0.0, 0.0, tcpa, abs(dcpa), "keep", north, east, 0.0,
                                  math.degrees(math.atan2(east, north))))
            continue
        wanted = str(rng.choice(list(spec.roles)))
        behaviour = "colregs" if rng.random() < spec.give_way_share else "keep"
        late = behaviour == "keep" and rng.random() < spec.manoeuvre_share
        for _ in range(MAX_TRIES):
            dchi = float(rng.uniform(-math.pi, math.pi))
            speed = _uniform(rng, _speeds(wanted, u, spec.target_speed_mps))
            course = own_course - dchi
            vn, ve = speed * math.cos(course), speed * math.sin(course)
            rn, re = vn - u * math.cos(own_course), ve - u * math.sin(own_course)
            rel = math.hypot(rn, re)
            if rel < LEAST_RELATIVE_SPEED_MPS:
                continue
            cn, ce = n_c - dcpa * re / rel, e_c + dcpa * rn / rel  # dcpa across the relative velocity
            t_m, start_course = None, None
            if late:  # it turns onto this course at t_m, from one 20-90 deg off it
                t_m = _uniform(rng, (0.2, 0.7)) * tcpa
                off = math.radians(_uniform(rng, (20.0, 90.0)))
                start_course = course + (off if rng.random() < 0.5 else -off)
                at_n, at_e = cn - vn * (tcpa - t_m), ce - ve * (tcpa - t_m)
                north = at_n - speed * math.cos(start_course) * t_m
                east = at_e - speed * math.sin(start_course) * t_m
            else:
                north, east = cn - vn * tcpa, ce - ve * tcpa
            if math.hypot(north, east) < LEAST_START_RANGE_M:
                continue
            t_r = max(tcpa - ROLE_LEAD_S, 0.0, t_m or 0.0)
            b_n, b_e, b_c = route.at(u * t_r)
            own = Body(b_n, b_e, u * math.cos(b_c), u * math.sin(b_c), 25.0)
            here = Body(cn - vn * (tcpa - t_r), ce - ve * (tcpa - t_r), vn, ve, 5.0)
            role = encounter_role(own, here, 0.2, u, in_doubt=False)
            if role == wanted:
                break
        else:
            raise ValueError(f"no {wanted} target found in {MAX_TRIES} draws of encounter {index}: own_speed_mps "
                             f"{list(spec.own_speed_mps)} and target_speed_mps {list(spec.target_speed_mps)} "
                             "leave it (almost) no geometry")
        targets.append(Target(role, wrap_pi(dchi), speed, tcpa, abs(dcpa), behaviour, north, east,
                              math.degrees(course) % 360.0, math.degrees(math.atan2(east, north)), t_m,
                              None if start_course is None else math.degrees(start_course) % 360.0))
    duration = max(t.tcpa_s for t in targets) + spec.after_cpa_s
    return Encounter(f"encounter-{spec.seed}-{index:05d}", index, u, tuple(targets), duration,
                     route_turn_deg=round(math.degrees(route.turn), 4), turn_north_m=route.corner_m,
                     from_rest=from_rest)


def _draw_sectors(spec: Encounters, index: int) -> Encounter:
    """The "sectors" generator (module docstring), the draws of before one for one."""
    rng = np.random.default_rng([spec.seed, index, 0x5EA])
    u = _uniform(rng, spec.own_speed_mps)
    n_targets = int(rng.integers(spec.targets[0], spec.targets[1] + 1))
    first_tcpa = _uniform(rng, spec.tcpa_s)
    targets = []
    for j in range(n_targets):
        role = str(rng.choice(list(spec.roles)))
        lo, hi = ROLE_SECTORS[role]
        dchi = _uniform(rng, (lo, hi))
        if role == "head-on" and rng.random() < 0.5:
            dchi = -dchi
        speed = _uniform(rng, _speeds(role, u, spec.target_speed_mps))
        tcpa = first_tcpa if j == 0 else first_tcpa + _uniform(rng, (-spec.stagger_s, spec.stagger_s))
        tcpa = max(tcpa, 30.0)
        dcpa = _uniform(rng, spec.dcpa_m) * (1.0 if rng.random() < 0.5 else -1.0)
        course = -dchi  # own course is 0 (north): chi_o = chi_b - dchi
        north, east = start_of(u, course, speed, tcpa, dcpa)
        behaviour = "colregs" if rng.random() < spec.give_way_share else "keep"
        targets.append(Target(role, dchi, speed, tcpa, abs(dcpa), behaviour, north, east,
                              math.degrees(course) % 360.0, math.degrees(math.atan2(east, north))))
    duration = max(t.tcpa_s for t in targets) + spec.after_cpa_s
    return Encounter(f"encounter-{spec.seed}-{index:05d}", index, u, tuple(targets), duration)


def encounters(spec: Encounters) -> Iterator[Encounter]:
    for i in range(spec.count):
        yield draw(spec, i)
