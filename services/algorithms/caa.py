"""Constant avoidance angle geometry and COLREGs rules (thesis ch. 5). Pure numerics, no I/O.

The formation is one system (6.2.3.3): centre = barycenter, velocity = mean vessel velocity; the
obstacle circle is inflated by the system radius (half the inter-vessel distance + hull radius), so
a cone that clears the inflated circle clears both hulls.

Edges of the extended vision cone (5.11): j = 1 is the port edge (a counter-clockwise turn), j = 2
the starboard edge (clockwise). The tangent angle from the centre to the circle of radius R at
distance d is asin(R / d) (7.6); the perpendicular-point construction of (5.11d) is its small-R/d
approximation, and Lemma 7.1 holds for the exact tangent, so that is what we use.

Obstacle-velocity compensation (5.1-5.10) with the sign logic of (5.7): gamma_vo from (5.9) in
[0, 2 pi); the triangle's interior angle has sine |sin(gamma_vo)|, and sgn(pi - gamma_vo) gives
gamma_ca its sign, which makes the relative velocity v_ca - v_o run exactly along the edge (the
overtaking case turns the wrong way without it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from usvcosim.contracts.base import ColregsRole
from usvcosim.services.algorithms.angles import TWO_PI, wrap_pi, wrap_pi_array


class Body(NamedTuple):
    """A circle moving with constant velocity: the formation system or an obstacle (3.20). A tuple, like
    Cone: COLAV makes one per obstacle every step."""

    north_m: float
    east_m: float
    velocity_north: float
    velocity_east: float
    radius_m: float

    @property
    def speed(self) -> float:
        return math.hypot(self.velocity_north, self.velocity_east)

    @property
    def course(self) -> float:
        return math.atan2(self.velocity_east, self.velocity_north)

    def on_course(self, course: float) -> Body:
        """The same body at the same speed on `course`."""
        u = self.speed
        return self._replace(velocity_north=u * math.cos(course), velocity_east=u * math.sin(course))


class Cone(NamedTuple):
    """The obstacle-velocity compensated extended vision cone V_c: edges chi_dca^(1), chi_dca^(2)."""

    port: float  # chi_dca^(1) (5.10), j = 1
    starboard: float  # chi_dca^(2), j = 2
    bearing: float  # gamma_o (5.11a)
    distance_m: float  # centre to centre
    safety_angle: float  # alpha_o used

    def contains(self, course: float) -> bool:
        """course in V_c: on the starboard side of the port edge and the port side of the starboard edge."""
        return wrap_pi(course - self.port) >= 0.0 and wrap_pi(course - self.starboard) <= 0.0

    def edge(self, j: int) -> float:
        return self.port if j == 1 else self.starboard


def tangent_angle(distance_m: float, radius_m: float) -> float:
    """gamma_t = asin(R / d) (7.6); pi/2 inside the circle."""
    return math.asin(min(1.0, radius_m / max(distance_m, 1e-9)))


def compensate(edge_angle: float, obstacle: Body, system_speed: float) -> float:
    """chi_dca = psi_alpha_o + gamma_ca (5.7)-(5.10) for one edge direction psi_alpha_o."""
    u_o = obstacle.speed
    if u_o < 1e-9:
        return edge_angle
    gamma_vo = math.fmod(math.pi - (obstacle.course - edge_angle), TWO_PI)  # (5.9)
    if gamma_vo < 0.0:
        gamma_vo += TWO_PI
    ratio = min(1.0, u_o * abs(math.sin(gamma_vo)) / max(system_speed, 1e-6))  # Assumption 5.1 (5.5)
    sign = 1.0 if gamma_vo < math.pi else (-1.0 if gamma_vo > math.pi else 0.0)
    return wrap_pi(edge_angle + sign * math.asin(ratio))  # (5.7), (5.10)


def vision_cone(system: Body, obstacle: Body, safety_angle: float, system_speed: float) -> Cone:
    """Extended vision cone (5.11) with velocity compensation (5.10) to the inflated obstacle circle."""
    dn, de = obstacle.north_m - system.north_m, obstacle.east_m - system.east_m
    d = math.hypot(dn, de)
    gamma_o = math.atan2(de, dn)  # (5.11a)
    half = tangent_angle(d, obstacle.radius_m + system.radius_m) + safety_angle  # (5.11c)
    port = compensate(wrap_pi(gamma_o - half), obstacle, system_speed)
    starboard = compensate(wrap_pi(gamma_o + half), obstacle, system_speed)
    return Cone(port, starboard, gamma_o, d, safety_angle)


@dataclass(slots=True)
class Sightline:
    """What (5.12a) seen from one obstacle needs besides the course tried: the obstacle's velocity, the
    line of sight gamma_o (5.11a) and the cone's half-angle gamma_t + alpha_o (5.11c). A search over
    many courses (the way out, the turn back) works it out once per obstacle."""

    velocity_north: float
    velocity_east: float
    bearing: float
    half: float

    def leads_in(self, velocity_north: float, velocity_east: float, margin: float = 0.0) -> bool:
        """The formation sailing with this velocity (its speed on the course tried) leads into the cone by
        more than `margin`: its velocity relative to the obstacle points into it."""
        rn = velocity_north - self.velocity_north
        re = velocity_east - self.velocity_east
        if math.hypot(rn, re) < 1e-9:
            return False  # moving with it: never closer
        return abs(wrap_pi(math.atan2(re, rn) - self.bearing)) < self.half - margin


def leading_in(lines: list[Sightline], velocity_north: np.ndarray, velocity_east: np.ndarray) -> np.ndarray:
    """`Sightline.leads_in` (margin 0) for many velocities at once: per velocity, whether it leads into any
    of the cones (numpy's atan2 and hypot may differ from math's in the last bit, which moves an answer
    only for a course within ~1e-16 rad of a cone's edge)."""
    hit = np.zeros(np.shape(velocity_north), dtype=bool)
    for line in lines:
        rn, re = velocity_north - line.velocity_north, velocity_east - line.velocity_east
        off = np.abs(wrap_pi_array(np.arctan2(re, rn) - line.bearing))
        hit |= (off < line.half) & (np.hypot(rn, re) >= 1e-9)
    return hit


def sightline(system: Body, obstacle: Body, safety_angle: float) -> Sightline:
    dn, de = obstacle.north_m - system.north_m, obstacle.east_m - system.east_m
    half = tangent_angle(math.hypot(dn, de), obstacle.radius_m + system.radius_m) + safety_angle
    return Sightline(obstacle.velocity_north, obstacle.velocity_east, math.atan2(de, dn), half)


def on_collision_course(system: Body, obstacle: Body, course: float, speed: float, safety_angle: float,
                        margin: float = 0.0) -> bool:
    """(5.12a) seen from the obstacle: sailing `course` at `speed`, the formation's velocity relative to
    the obstacle points into the extended vision cone (half-angle gamma_t + alpha_o about the line of
    sight, 5.11), by more than `margin`.

    For an obstacle slower than the formation (Assumption 5.1 with one solution) this is exactly
    `course` between the compensated edges of (5.10), which are the courses whose relative velocity
    runs along the cone's edges (a property test checks the two agree). It stays right where (5.10)'s
    interval does not: an obstacle faster than the formation (overtaking it from behind), for which
    the courses that lead into the cone are not the interval between the two compensated edges."""
    return sightline(system, obstacle, safety_angle).leads_in(speed * math.cos(course), speed * math.sin(course),
                                                              margin)


def cpa(system: Body, obstacle: Body, eps: float = 1e-6) -> tuple[float, float]:
    """(t_CPA, d_CPA) under constant velocities (5.29)-(5.30); t_CPA >= 0."""
    pn, pe = obstacle.north_m - system.north_m, obstacle.east_m - system.east_m
    vn, ve = obstacle.velocity_north - system.velocity_north, obstacle.velocity_east - system.velocity_east
    v2 = vn * vn + ve * ve
    t = 0.0 if v2 < eps * eps else max(0.0, -(pn * vn + pe * ve) / v2)
    return t, math.hypot(pn + t * vn, pe + t * ve)


def min_distance_safety_angle(delta_m: float, system: Body, obstacle: Body, method: str) -> float:
    """alpha_o from a wanted minimum centre distance (5.28)-(5.31).

    "cpa": the thesis's alpha_o = atan(delta / d_CPA) (5.31) (atan(delta / d) for a static obstacle).
    "tangent": the exact angle at which the relative motion along the edge is tangent to the circle
    of radius delta + R_o around the obstacle: asin((delta + R_o) / d) - asin(R / d)."""
    d = math.hypot(obstacle.north_m - system.north_m, obstacle.east_m - system.east_m)
    if method == "tangent":
        wanted = math.asin(min(1.0, (delta_m + obstacle.radius_m) / max(d, 1e-9)))
        return max(0.0, wanted - tangent_angle(d, obstacle.radius_m + system.radius_m))
    _, d_cpa = cpa(system, obstacle)
    return math.atan(delta_m / max(d_cpa if obstacle.speed > 1e-6 else d, 1e-6))


# --- COLREGs (5.17)-(5.25) --------------------------------------------------------------------------

HEAD_ON = 29.0 * math.pi / 30.0
ABAFT = 3.0 * math.pi / 8.0


def classify(system: Body, obstacle: Body, static_speed_mps: float, own_speed: float | None = None) -> ColregsRole:
    """'static' | 'head-on' | 'give-way' | 'stand-on' | 'overtaking' | 'overtaken' by course difference;
    overtaking or overtaken by comparing `own_speed` (default the system's speed) with the obstacle's."""
    if obstacle.speed < static_speed_mps:
        return "static"
    dchi = wrap_pi(system.course - obstacle.course)  # (5.17)
    if abs(dchi) >= HEAD_ON:
        return "head-on"  # (5.18)
    if ABAFT <= dchi:
        return "give-way"  # (5.20)
    if dchi <= -ABAFT:
        return "stand-on"  # (5.22)
    own = system.speed if own_speed is None else own_speed
    return "overtaking" if own > obstacle.speed else "overtaken"  # (5.24)


#: Rule 13(b): a vessel is overtaking when it comes up from more than 22.5 deg abaft the other's beam.
ABAFT_THE_BEAM = math.pi / 2 + math.pi / 8


def _bearings(system: Body, obstacle: Body) -> tuple[float, float]:
    """(the obstacle's bearing from the formation's course, the formation's from the obstacle's course)."""
    dn, de = obstacle.north_m - system.north_m, obstacle.east_m - system.east_m
    return wrap_pi(math.atan2(de, dn) - system.course), wrap_pi(math.atan2(-de, -dn) - obstacle.course)


def _abaft(system: Body, obstacle: Body) -> tuple[float, bool, bool]:
    """The obstacle's bearing from the formation's course, and rule 13(b) both ways: (bearing, the
    formation comes up from more than 22.5 deg abaft the obstacle's beam, the obstacle from abaft the
    formation's)."""
    bearing, back = _bearings(system, obstacle)
    return bearing, abs(back) > ABAFT_THE_BEAM, abs(bearing) > ABAFT_THE_BEAM


#: Rule 14(c): "when a vessel is in any doubt as to whether such a situation exists she shall assume that it
#: does". In doubt: each vessel sees the other within this of its bow (the head-on sector of Woerner's
#: evaluator, colregs_scores.classify) though the courses differ by less than (5.18)'s 174 deg.
HEAD_ON_BOW = math.radians(30.0)


def bow_to_bow(system: Body, obstacle: Body) -> bool:
    """Each within HEAD_ON_BOW of the other's bow: the vessels meet nearly end on (rule 14(a))."""
    beta, alpha = _bearings(system, obstacle)
    return abs(beta) < HEAD_ON_BOW and abs(alpha) < HEAD_ON_BOW


def encounter_role(system: Body, obstacle: Body, static_speed_mps: float, own_speed: float | None = None,
                   in_doubt: bool = True) -> ColregsRole:
    """The role COLAV acts by: the thesis's course-difference sectors (5.17)-(5.22), and in (5.24)'s sector
    (a course difference below 67.5 deg) rule 13(b)'s definition before (5.24)'s speed comparison: the
    formation overtakes only when it comes up from more than 22.5 deg abaft the other's beam, and is
    overtaken only when the other comes up from abaft its own (the faster of the two when both). A vessel
    in that sector that does neither is crossing at a fine angle, rule 15: from starboard the formation
    gives way, from port it stands on. (5.24) alone called a vessel on the starboard bow crossing at a fine
    angle "overtaking", and (5.25) then turned the formation to port across its bow.

    `in_doubt`: a crossing vessel met nearly end on (`bow_to_bow`) is head-on (rule 14(c)). (5.18)'s
    sector alone made a vessel on the port bow 153 deg off reciprocal one to stand on for; the formation
    held course until rule 17(a)(ii)'s action, found it critical and turned to port round it."""
    role = classify(system, obstacle, static_speed_mps, own_speed)
    if role in ("give-way", "stand-on") and in_doubt and bow_to_bow(system, obstacle):
        return "head-on"
    if role not in ("overtaking", "overtaken"):
        return role
    bearing, we_overtake, it_overtakes = _abaft(system, obstacle)
    if we_overtake and it_overtakes:
        return role  # (5.24): the faster one overtakes
    if we_overtake:
        return "overtaking"
    if it_overtakes:
        return "overtaken"
    return "give-way" if bearing > 0.0 else "stand-on"


def rule_situation(system: Body, obstacle: Body, static_speed_mps: float, own_speed: float | None = None
                   ) -> ColregsRole:
    """The COLREGS situation by the rules' own definitions rather than the thesis's course-difference sectors:
    overtaking and being overtaken by rule 13(b)'s bearing (the one coming up from more than 22.5 deg
    abaft the other's beam; the faster of the two when both are), head-on by (5.18)'s reciprocal courses
    with the other ahead of the beam (rule 14), and any other vessel crossing (rule 15): from starboard
    the formation gives way, from port it stands on. A vessel crossing from the starboard bow at a fine
    angle, which (5.24)'s sectors call overtaking, is a crossing vessel here."""
    if obstacle.speed < static_speed_mps:
        return "static"
    own = system.speed if own_speed is None else own_speed
    bearing, we_overtake, it_overtakes = _abaft(system, obstacle)
    if we_overtake and it_overtakes:
        return "overtaking" if own > obstacle.speed else "overtaken"
    if we_overtake:
        return "overtaking"
    if it_overtakes:
        return "overtaken"
    if abs(wrap_pi(system.course - obstacle.course)) >= HEAD_ON and abs(bearing) < math.pi / 2:
        return "head-on"
    return "give-way" if bearing > 0.0 else "stand-on"


def nearest_edge(cone: Cone, course: float, tie_band_rad: float) -> int:
    """(5.16)/(5.27): the edge closest to the current course; starboard inside the tie band, so that
    two vessels computing it apart with slightly different inputs agree."""
    to_port = abs(wrap_pi(cone.port - course))
    to_starboard = abs(wrap_pi(cone.starboard - course))
    return 2 if to_starboard <= to_port + tie_band_rad else 1


def turning_edge(role: str, cone: Cone, course: float, tie_band_rad: float, epsilon_overtake: float) -> int | None:
    """The edge j to follow for a role, None where the rules say keep course and speed."""
    if role in ("head-on", "give-way"):
        return 2  # (5.19), (5.21)
    if role == "overtaking":
        return 2 if wrap_pi(cone.starboard - course) < epsilon_overtake else 1  # (5.25)
    if role == "static":
        return nearest_edge(cone, course, tie_band_rad)  # (5.16)
    return None  # stand-on (5.23), overtaken


# --- several obstacles (section 5.6) -----------------------------------------------------------------

@dataclass(frozen=True)
class MergedCone:
    port: float
    starboard: float
    members: tuple[int, ...]  # indices of the obstacles in it


def merge_cones(cones: list[Cone], reference: float, system_radius_m: float) -> list[MergedCone]:
    """Merge overlapping cones, and cones whose gap is narrower than the formation (a passage the
    system cannot fit through: gap angle * distance < 2 * system radius). Angles are handled as
    offsets from `reference` (the desired course) so wrap-around cannot split a cone."""
    spans: list[list[Any]] = []
    for i, c in enumerate(cones):
        lo = wrap_pi(c.port - reference)
        hi = lo + (wrap_pi(c.starboard - c.port) % TWO_PI)
        spans.append([lo, hi, [i], c.distance_m])
    spans.sort(key=lambda s: s[0])
    merged: list[list[Any]] = []
    for s in spans:
        if merged:
            last = merged[-1]
            gap = s[0] - last[1]
            passage = gap * min(last[3], s[3])
            if gap <= 0.0 or passage < 2.0 * system_radius_m:
                last[1] = max(last[1], s[1])
                last[2] = last[2] + s[2]
                last[3] = min(last[3], s[3])
                continue
        merged.append(list(s))
    return [MergedCone(wrap_pi(lo + reference), wrap_pi(hi + reference), tuple(members))
            for lo, hi, members, _ in merged]


#: Which role's action wins when obstacles of one merged cone disagree (document: README, COLAV).
ROLE_PRIORITY: tuple[ColregsRole, ...] = ("head-on", "give-way", "overtaking", "static", "stand-on", "overtaken")
