"""COLAV mode logic over time (thesis 5.2-5.7): entering and leaving collision-avoidance mode,
COLREGs role and turning direction, critical mode, CPA-time hysteresis, several obstacles.
Pure numerics; the colav service core wraps it for the bus.

The thesis's method, and where we go beyond it (each deviation has its reason in the README, "How it
decides"):

* Entering (5.12): the desired course chi_d (the route's LOS course) leads into an obstacle's cone
  and the obstacle is within d_ca - or, beyond the thesis, its closest point of approach is less
  than `t_ca_s` away on collision course (a fast target would otherwise be met with too little
  time to turn). "Leads into the cone" is decided in the obstacle's frame (caa.on_collision_course),
  which equals (5.10)'s interval between the compensated edges for a slower obstacle and stays right
  for a faster one. The compensation (5.7) uses the formation's commanded speed U_d (6.32), the
  speed it sails the avoidance segment at.
* The avoidance course: the cone edge j of the COLREGs role (5.16-5.25), followed while the entry
  circle turns (6.60), then held (constant avoidance angle). Held, not forgotten: when the held
  course leads into the cone again by more than `retarget_margin_rad` (the target manoeuvred, the
  formation was still accelerating) a new turn to the edge begins.
* Critical mode (5.26-5.27): the obstacle is within d_critical (or, standing on or being overtaken,
  its CPA is less than `stand_on_tcpa_s` away: COLREG rule 17(a)(ii), act once it is apparent the
  give-way vessel does not) and what the formation does now - the held course, the stand-on course,
  the route - still leads into the cone; or the obstacle is already within d_critical when CA mode
  is entered (found late). Then the nearest edge with the critical safety angle.
* Leaving (5.13-5.15, 5.29): the desired course lies outside the cone on the side the manoeuvre went
  round, by `exit_margin_rad`, and the CPA time measured at entry has passed. Hysteresis the other
  way too: CA mode is not entered again for the same obstacle within `reentry_delay_s` of leaving
  it, unless it is within d_critical on collision course.

* The way out (`_free`): never past the reverse of the formation's course; where it needs a turn of
  more than 60 deg or no course clears the cones (targets faster than the formation), checked against
  the predicted motion (the turn on R_c, 6.58, then straight) and replaced by the course of the side
  with the most predicted clearance if it would pass closer than `cpa_margin_m`. While turning, a
  route that clears only on the far side of the cone is not turned back to (5.13)-(5.15).
* Not to port for a head-on or crossing vessel (rules 14, 15, 17(c)): a port turn chosen for an
  overtaken or static obstacle becomes a starboard one when such a vessel takes part or joins.

Several obstacles (5.6): every obstacle within reach gets a cone; overlapping cones, and cones
whose gap is narrower than the formation, are merged. When the dynamic obstacles of the merged cone
the desired course points into disagree on their COLREGs role, one role is applied to all of them:
the first of ROLE_PRIORITY (head-on, give-way, overtaking, static, stand-on, overtaken) - any
obligation to turn starboard outranks the right to stand on; static obstacles in a cone with dynamic
ones defer to the dynamic role. Critical mode overrides every role.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from usvcosim.contracts.base import ColregsRole, Turn
from usvcosim.services.algorithms.angles import wrap_pi, wrap_pi_array
from usvcosim.services.algorithms.caa import (
    ROLE_PRIORITY,
    Body,
    Cone,
    MergedCone,
    Sightline,
    classify,
    cpa,
    leading_in,
    merge_cones,
    min_distance_safety_angle,
    sightline,
    turning_edge,
    vision_cone,
)
from usvcosim.services.algorithms.prediction import predicted_clearance


@dataclass(frozen=True)
class ColavParameters:
    d_ca_m: float = 345.0
    d_critical_m: float = 195.0
    alpha_o_rad: float = math.pi / 8
    alpha_critical_rad: float = 7 * math.pi / 24
    min_distance_m: float = 0.0  # delta; > 0 enables (5.28)-(5.31)
    min_distance_method: str = "tangent"
    epsilon_overtake_rad: float = 0.0
    tie_band_rad: float = math.radians(2.0)
    static_speed_mps: float = 0.2
    critical_extra_hysteresis_s: float = 10.0
    speed_mps: float = 5.0  # U_d, the formation's commanded speed (compensation 5.7, collision-course tests)
    t_ca_s: float = 45.0
    cpa_margin_m: float = 30.0  # d_CPA below R_system + R_obstacle + this: on collision course by the CPA
    stand_on_tcpa_s: float = 60.0
    exit_margin_rad: float = math.radians(2.0)
    reentry_delay_s: float = 15.0
    retarget_margin_rad: float = math.radians(1.0)
    turn_radius_m: float = 125.0  # R_c (6.58): the formation's path turns on this circle
    predict_turn_rad: float = math.radians(60.0)  # a course needing a larger turn is checked against the motion
    predict_horizon_s: float = 120.0
    predict_step_s: float = 1.0


@dataclass
class Decision:
    ca_mode: bool = False
    critical_mode: bool = False
    avoidance_course: float | None = None  # the course to follow; None: keep to the route
    obstacle: str | None = None
    colregs: ColregsRole | None = None
    turn: Turn = "none"
    safety_angle: float | None = None
    distance_m: float | None = None
    t_cpa_s: float | None = None


@dataclass
class Encounter:
    obstacle: str
    colregs: ColregsRole
    turn: Turn
    critical_mode: bool
    t_in: float
    t_out: float | None = None


TURNS: dict[int | None, Turn] = {1: "port", 2: "starboard", None: "none"}  # the edge j followed


@dataclass
class _Active:
    members: list[str]
    role: ColregsRole
    j: int | None  # the edge followed; None: keep course (stand-on) or keep to the route (overtaken)
    course: float | None  # the avoidance course commanded now (held between turns)
    hold_until: float  # (5.29)
    critical: bool
    primary: str
    encounters: dict[str, Encounter] = field(default_factory=dict)  # one per obstacle taking part

    @property
    def turn(self) -> Turn:
        return TURNS[self.j]


#: Roles of vessels for which the formation does not turn to port (COLREG rules 14, 15 and 17(c)):
#: head-on, one crossing from starboard (give way to starboard, not ahead of it), one crossing from port.
CROSSING_ROLES = ("head-on", "give-way", "stand-on")


def _starboard_for_crossing(j: int | None, roles: Iterable[str]) -> int | None:
    """A turn to port (j = 1, chosen for an overtaken or a static obstacle) becomes one to starboard when
    a crossing or head-on vessel takes part: rule 14 (head-on: alter to starboard), rule 15 (avoid
    crossing ahead of a vessel on the starboard side), rule 17(c) (not to port for a vessel on the port
    side). Other values pass through."""
    if j == 1 and any(r in CROSSING_ROLES for r in roles):
        return 2
    return j


def _distance(a: Body, b: Body) -> float:
    return math.hypot(b.north_m - a.north_m, b.east_m - a.east_m)


def _edges(m: MergedCone) -> Cone:
    return Cone(m.port, m.starboard, 0.0, 0.0, 0.0)


def _inside(course: float, intervals: list[MergedCone], margin: float = 0.0) -> MergedCone | None:
    """The merged cone `course` lies strictly inside of (by more than `margin`), if any."""
    for m in intervals:
        if wrap_pi(course - m.port) > margin and wrap_pi(course - m.starboard) < -margin:
            return m
    return None


def free_course(course: float, j: int, intervals: list[MergedCone]) -> float:
    """The first course from `course` towards side j (1: port, counter-clockwise; 2: starboard) that
    lies in no cone: the edge of the cone it is in, of the next one if that edge is in another, and so
    on - for one obstacle the edge chi_dca^(j) of (5.10), for several the way round all of them."""
    c = course
    for _ in range(len(intervals) + 1):
        m = _inside(c, intervals)
        if m is None:
            return c
        c = m.starboard if j == 2 else m.port
    return c


@dataclass
class Colav:
    p: ColavParameters
    active: _Active | None = None
    log: list[Encounter] = field(default_factory=list)
    left_at: dict[str, float] = field(default_factory=dict)  # obstacle -> when CA mode for it was left

    # --- geometry ----------------------------------------------------------------------------------
    def _alpha(self, system: Body, obstacle: Body, critical: bool) -> float:
        if critical:
            return self.p.alpha_critical_rad
        if self.p.min_distance_m > 0.0:
            return min_distance_safety_angle(self.p.min_distance_m, system, obstacle, self.p.min_distance_method)
        return self.p.alpha_o_rad

    def _speed(self, system: Body) -> float:
        return max(self.p.speed_mps, 0.5)

    def _cones(self, system: Body, obstacles: dict[str, Body], names: list[str], critical: bool
               ) -> dict[str, Cone]:
        speed = self._speed(system)
        return {n: vision_cone(system, obstacles[n], self._alpha(system, obstacles[n], critical), speed)
                for n in names}

    def _sightlines(self, system: Body, obstacles: dict[str, Body], names: list[str], critical: bool
                    ) -> list[Sightline]:
        return [sightline(system, obstacles[n], self._alpha(system, obstacles[n], critical)) for n in names]

    def _leads_in(self, system: Body, obstacles: dict[str, Body], names: list[str], course: float,
                  critical: bool, margin: float = 0.0, speed: float | None = None) -> list[str]:
        """The obstacles that sailing `course` (at the commanded speed) leads into the cone of."""
        u = self._speed(system) if speed is None else speed
        vn, ve = u * math.cos(course), u * math.sin(course)
        return [n for n, line in zip(names, self._sightlines(system, obstacles, names, critical), strict=True)
                if line.leads_in(vn, ve, margin)]

    def _reachable(self, system: Body, o: Body) -> bool:
        """Within d_ca, or (beyond the thesis) its CPA closer than t_ca_s on collision course."""
        if _distance(system, o) <= self.p.d_ca_m:
            return True
        t_cpa, d_cpa = cpa(system, o)
        return 0.0 < t_cpa <= self.p.t_ca_s and d_cpa <= system.radius_m + o.radius_m + self.p.cpa_margin_m

    def _merged_of(self, system: Body, cones: dict[str, Cone], course: float, primary: str) -> MergedCone:
        merged = merge_cones(list(cones.values()), course, system.radius_m)
        names = list(cones)
        return next((m for m in merged if names.index(primary) in m.members), merged[0])

    def _role(self, system: Body, obstacles: dict[str, Body], members: list[str]
              ) -> tuple[ColregsRole, dict[str, ColregsRole]]:
        """The one role applied to all members (ROLE_PRIORITY), and each member's own."""
        roles = {n: classify(system, obstacles[n], self.p.static_speed_mps, self._speed(system)) for n in members}
        dynamic: list[ColregsRole] = [r for r in roles.values() if r != "static"]
        return min(dynamic or ["static"], key=ROLE_PRIORITY.index), roles

    def _join(self, t: float, names: list[str], roles: dict[str, ColregsRole]) -> None:
        """Start the encounter records of obstacles taking part from now on."""
        a = self.active
        assert a is not None
        for n in names:
            if n not in a.encounters:
                enc = Encounter(n, roles[n], a.turn, a.critical, round(t, 6))
                a.encounters[n] = enc
                self.log.append(enc)

    # --- one step ----------------------------------------------------------------------------------
    def step(self, t: float, system: Body, desired_course: float, obstacles: dict[str, Body],
             turning: bool = False, following: float | None = None) -> Decision:
        """`turning`: the formation's path is on an inscribed circle of a CA manoeuvre (6.60);
        `following`: the angle of the straight CA segment it follows, when it does."""
        near = [n for n, o in obstacles.items() if self._reachable(system, o)]
        if self.active is None:
            return self._maybe_enter(t, system, desired_course, obstacles, near)
        if self.active.course is not None and following is not None and not turning and abs(
                wrap_pi(following - self.active.course)) < self.p.retarget_margin_rad:
            self.active.course = following  # the circle ended on the edge it last saw: hold what is followed
        return self._continue(t, system, desired_course, obstacles, near, turning)

    # --- entering (5.12) ---------------------------------------------------------------------------
    def _intervals(self, system: Body, obstacles: dict[str, Body], names: list[str], critical: bool,
                   reference: float) -> list[MergedCone]:
        cones = self._cones(system, obstacles, names, critical)
        return merge_cones(list(cones.values()), reference, system.radius_m) if names else []

    def _threat(self, system: Body, obstacles: dict[str, Body], near: list[str], course: float
                ) -> MergedCone | None:
        """The merged cone `course` leads into: into an obstacle's cone, or into a gap too narrow for the
        formation (5.6)."""
        hit = self._leads_in(system, obstacles, near, course, critical=False)
        for m in self._intervals(system, obstacles, near, False, course):
            if _edges(m).contains(course) or any(near[i] in hit for i in m.members):
                return m
        return None

    def _maybe_enter(self, t: float, system: Body, course: float, obstacles: dict[str, Body],
                     near: list[str]) -> Decision:
        def allowed(n: str) -> bool:  # hysteresis on re-entry, unless it is critically close on collision course
            left = self.left_at.get(n)
            if left is None or t - left >= self.p.reentry_delay_s:
                return True
            return (_distance(system, obstacles[n]) <= self.p.d_critical_m
                    and bool(self._leads_in(system, obstacles, [n], system.course, False, speed=system.speed)))

        near = [n for n in near if allowed(n)]
        merged = self._threat(system, obstacles, near, course)
        if merged is None:
            return Decision()
        members = [near[i] for i in merged.members]
        primary = min(members, key=lambda n: _distance(system, obstacles[n]))
        role, roles = self._role(system, obstacles, members)
        j = _starboard_for_crossing(turning_edge(role, _edges(merged), system.course, self.p.tie_band_rad,
                                                 self.p.epsilon_overtake_rad), roles.values())
        if j is not None:  # rule 2 (good seamanship): not round the far side of several cones if the other side is near
            intervals = self._intervals(system, obstacles, members, False, course)
            way = abs(wrap_pi(self._free(system, obstacles, members, course, j, False, intervals) - course))
            other = abs(wrap_pi(self._free(system, obstacles, members, course, 3 - j, False, intervals) - course))
            if way > math.pi / 2 and other < way:  # still not to port for a crossing or head-on vessel
                j = _starboard_for_crossing(3 - j, roles.values())
        t_cpa = max(cpa(system, obstacles[n])[0] for n in members)  # (5.29): hysteresis time
        hold = system.course if role == "stand-on" else None  # (5.23): keep course; overtaken: keep on
        self.active = _Active(members, role, j, None if j is not None else hold, t + t_cpa, False, primary)
        self._join(t, members, roles)
        if min(_distance(system, obstacles[n]) for n in members) <= self.p.d_critical_m:
            self._enter_critical(t, system, obstacles, members)  # found late (5.26)
        return self._continue(t, system, course, obstacles, near, turning=True)

    # --- while avoiding ----------------------------------------------------------------------------
    def _continue(self, t: float, system: Body, course: float, obstacles: dict[str, Body], near: list[str],
                  turning: bool) -> Decision:
        a = self.active
        assert a is not None
        a.members = [n for n in a.members if n in obstacles]
        # an obstacle that what the formation does now leads into joins; a formation that keeps on
        # (stand-on, overtaken) takes up the role of one it must act for
        doing = a.course if a.course is not None else course
        joining = [n for n in self._leads_in(system, obstacles, near, doing, a.critical) if n not in a.members]
        if joining:
            a.members += joining
            role, roles = self._role(system, obstacles, a.members)
            self._join(t, joining, roles)
            if a.j is None and not a.critical and ROLE_PRIORITY.index(role) < ROLE_PRIORITY.index(a.role):
                merged = self._threat(system, obstacles, a.members, doing)
                a.role = role
                edge = turning_edge(role, _edges(merged), system.course, self.p.tie_band_rad,
                                    self.p.epsilon_overtake_rad) if merged else None
                a.j = _starboard_for_crossing(edge, roles.values())
                a.course = None if a.j is not None else (system.course if role == "stand-on" else None)
                for enc in a.encounters.values():
                    enc.turn = a.turn
            elif a.j == 1 and not a.critical and _starboard_for_crossing(1, [roles[n] for n in joining]) == 2:
                # a crossing or head-on vessel joined a turn to port: to starboard instead, where that way
                # out is within 90 deg of the course (rule 2, as at entry: not a sharp turn across the
                # obstacle the formation is already going round)
                intervals = self._intervals(system, obstacles, a.members, False, course)
                way = self._free(system, obstacles, a.members, course, 2, False, intervals)
                if abs(wrap_pi(way - system.course)) <= math.pi / 2:
                    a.j, a.course = 2, None
                    for enc in a.encounters.values():
                        enc.turn = a.turn
            a.hold_until = max(a.hold_until, t + max(cpa(system, obstacles[n])[0] for n in joining))
        members = a.members
        if not a.critical and self._critical_now(system, obstacles, members, course):
            self._enter_critical(t, system, obstacles, members)
        intervals = self._intervals(system, obstacles, members, a.critical, course)
        if a.j is not None:
            # while the entry circle turns (6.60) the course follows the cone: the first free course from
            # the route on side j; then it is held, and turned again only when it leads into a cone (the
            # target manoeuvred, another joined, the formation's speed changed)
            if turning or a.course is None:
                target = self._free(system, obstacles, members, course, a.j, a.critical, intervals)
                if a.course is not None and abs(wrap_pi(target - course)) < 1e-9 and not self._turn_back_clear(
                        system, obstacles, members, course, a.course, intervals, a.critical):
                    # the route is clear, but only on the far side of the cone: going back to it would cross
                    # the obstacle's path ahead of it (5.13)-(5.15) - keep to side j
                    target = self._free(system, obstacles, members, a.course, a.j, a.critical, intervals)
                a.course = target
            elif self._leads_in(system, obstacles, members, a.course, a.critical, self.p.retarget_margin_rad):
                a.course = self._free(system, obstacles, members, a.course, a.j, a.critical, intervals)
        # leaving (5.13)-(5.15) once the CPA hysteresis (5.29) has run out: the desired course is clear of
        # every cone by the margin, and turning back to it from the course held crosses none (5.14)
        if a.j is not None and a.course is not None:
            clear = self._turn_back_clear(system, obstacles, members, course, a.course, intervals, a.critical)
        else:
            clear = not self._leads_in(system, obstacles, members, course, a.critical, -self.p.exit_margin_rad)
        far = all(not self._reachable(system, obstacles[n]) for n in members)
        if t >= a.hold_until and (clear or far):
            for enc in a.encounters.values():
                enc.t_out = round(t, 6)
            for n in members:
                self.left_at[n] = t
            self.active = None
            return Decision()
        primary = vision_cone(system, obstacles[a.primary],
                              self._alpha(system, obstacles[a.primary], a.critical), self._speed(system))
        t_cpa, _ = cpa(system, obstacles[a.primary])
        return Decision(True, a.critical, a.course, a.primary, a.role, a.turn, primary.safety_angle,
                        primary.distance_m, t_cpa)

    def _free(self, system: Body, obstacles: dict[str, Body], members: list[str], start: float, j: int,
              critical: bool, intervals: list[MergedCone]) -> float:
        """The first course from `start` towards side j that leads into no cone: free_course over the
        compensated edges (5.10), and where that still leads into an obstacle's cone (an obstacle
        faster than the formation, for which the compensated interval is not the set of courses that
        lead in) the first such course found by turning further, to 0.01 deg - never past the reverse
        of the formation's course on side j (a search that went on round the circle commanded a turn
        through the other side, into the obstacle it was avoiding); the wanted safety angle first,
        then alpha_o.

        The cone is a straight-line, constant-velocity test: it assumes the formation is on the new
        course at once. Where the course found needs a turn of more than `predict_turn_rad` (the
        formation turns on a circle of radius R_c, 6.58: a 90 deg turn takes some 40 s at 5 m/s), or
        it was found by turning on (an obstacle faster than the formation), or no course clears (one
        closing from astern has no way out of a wide cone), the course is checked against the
        predicted motion (`predicted_clearance`: the turn on R_c, then the straight course, the
        obstacles at constant velocity): if it would
        pass closer than `cpa_margin_m` and another course of side j would keep more clearance, the
        course of side j with the most predicted clearance is taken instead."""
        edge = free_course(start, j, intervals)
        c: float | None = edge
        if self._within(system, edge, j) and not self._leads_in(system, obstacles, members, edge, critical, 1e-6):
            if abs(wrap_pi(edge - system.course)) <= self.p.predict_turn_rad:
                return edge  # an edge of (5.10), outside the cone, a turn the cone's straight-line view holds for
        else:
            c = None
            origin = start
            for alpha in dict.fromkeys([self.p.alpha_critical_rad if critical else self.p.alpha_o_rad,
                                        self.p.alpha_o_rad]):
                c = self._sweep(system, obstacles, members, origin, j, alpha)
                if c is not None:
                    break
        courses = [start, *self._trials(system, start, j)]
        clearance = self.predicted_clearance(system, [obstacles[n] for n in members],
                                             courses if c is None else [*courses, c])  # one pass, c last
        best = int(np.argmax(clearance[:len(courses)]))
        if c is None:
            return courses[best]
        return c if float(clearance[-1]) >= min(float(clearance[best]), self.p.cpa_margin_m) else courses[best]

    def predicted_clearance(self, system: Body, others: list[Body], courses: list[float]) -> np.ndarray:
        """prediction.predicted_clearance with this COLAV's U_d, R_c and horizon."""
        return predicted_clearance(system, others, courses, self._speed(system), self.p.turn_radius_m,
                                   self.p.predict_horizon_s, self.p.predict_step_s)

    def _within(self, system: Body, course: float, j: int) -> bool:
        """`course` is reached from the formation's course by turning to side j at most to its reverse
        (or back to the other side by at most 90 deg: an edge that moved back as the cone shrank)."""
        sign = 1.0 if j == 2 else -1.0
        return wrap_pi(sign * (course - system.course)) >= -math.pi / 2

    def _trials(self, system: Body, start: float, j: int, step: float = math.radians(2.0)) -> list[float]:
        """Courses from `start` towards side j in steps of `step`, up to the reverse of the formation's course."""
        sign = 1.0 if j == 2 else -1.0
        turned = wrap_pi(sign * (start - system.course))
        n = max(0, int((math.pi - turned) / step))
        return wrap_pi_array(start + sign * step * np.arange(1.0, n + 1.0)).tolist()  # the bits of wrap_pi

    def _sweep(self, system: Body, obstacles: dict[str, Body], members: list[str], start: float, j: int,
               alpha: float) -> float | None:
        """Turn from `start` towards side j in 2 deg steps (up to the reverse of the formation's course)
        until the course leads into no member's cone of safety angle `alpha` (then bisect to 0.01 deg);
        None if no course does."""
        speed = self._speed(system)
        lines = [sightline(system, obstacles[n], alpha) for n in members]

        def leads_in(course: float) -> bool:
            vn, ve = speed * math.cos(course), speed * math.sin(course)
            return any(line.leads_in(vn, ve) for line in lines)

        sign = 1.0 if j == 2 else -1.0
        step = math.radians(2.0)
        trials = self._trials(system, start, j)
        courses = np.array(trials)
        clear = np.flatnonzero(~leading_in(lines, speed * np.cos(courses), speed * np.sin(courses)))
        if not len(clear):
            return None
        inside = trials[clear[0] - 1] if clear[0] else start  # the last course inside, the first outside
        lo, hi = 0.0, step
        for _ in range(8):
            mid = 0.5 * (lo + hi)
            if leads_in(wrap_pi(inside + sign * mid)):
                lo = mid
            else:
                hi = mid
        return wrap_pi(inside + sign * hi)

    def _turn_back_clear(self, system: Body, obstacles: dict[str, Body], members: list[str], desired: float,
                         held: float, intervals: list[MergedCone], critical: bool) -> bool:
        """(5.13)-(5.15) for any number of cones: no course on the short way from `held` back to
        `desired`, `desired` included, lies in a cone widened by the exit margin (nor leads into one,
        for an obstacle faster than the formation)."""
        sweep = wrap_pi(desired - held)
        n = max(1, int(abs(sweep) / math.radians(1.0)))
        speed, margin = self._speed(system), -self.p.exit_margin_rad
        lines = self._sightlines(system, obstacles, members, critical)
        for i in range(1, n + 1):
            c = wrap_pi(held + sweep * i / n)
            if _inside(c, intervals, margin) is not None:
                return False
            vn, ve = speed * math.cos(c), speed * math.sin(c)
            if any(line.leads_in(vn, ve, margin) for line in lines):
                return False
        return True

    def _critical_now(self, system: Body, obstacles: dict[str, Body], members: list[str], route: float) -> bool:
        """(5.26): close - within d_critical, or standing on / overtaken with the CPA less than
        stand_on_tcpa_s away (rule 17(a)(ii)) - and what the formation does now still leads into the cone."""
        a = self.active
        assert a is not None
        doing = a.course if a.course is not None else route
        for n in self._leads_in(system, obstacles, members, doing, False, self.p.retarget_margin_rad):
            o = obstacles[n]
            if _distance(system, o) <= self.p.d_critical_m:
                return True
            if a.role in ("stand-on", "overtaken"):
                t_cpa, d_cpa = cpa(system, o)
                on_course = d_cpa <= system.radius_m + o.radius_m + self.p.cpa_margin_m
                if 0.0 < t_cpa <= self.p.stand_on_tcpa_s and on_course:
                    return True
        return False

    def _enter_critical(self, t: float, system: Body, obstacles: dict[str, Body], members: list[str]) -> None:
        """(5.27): the nearest way out of the critical cones from the current course (starboard within
        the tie band), among the ways out that the predicted motion says keep the cpa margin."""
        a = self.active
        assert a is not None
        a.critical = True
        intervals = self._intervals(system, obstacles, members, True, system.course)
        chi = system.course
        port = self._free(system, obstacles, members, chi, 1, True, intervals)
        starboard = self._free(system, obstacles, members, chi, 2, True, intervals)
        to_port, to_starboard = abs(wrap_pi(port - chi)), abs(wrap_pi(starboard - chi))
        # with a head-on or crossing vessel taking part, starboard, unless the predicted motion says it
        # touches; else a side whose course clears the critical cones and keeps the cpa margin in the
        # predicted motion (the turn on R_c) beats one that does not; of two that do, the nearer (5.27); of two that do
        # not (an obstacle faster than the formation, a turn too long for the time left), the one with
        # the more predicted clearance
        others = [obstacles[n] for n in members]
        predicted = self.predicted_clearance(system, others, [port, starboard])
        good = [not self._leads_in(system, obstacles, members, c, True, 1e-6) and float(m) >= self.p.cpa_margin_m
                for c, m in zip((port, starboard), predicted, strict=True)]
        if _starboard_for_crossing(1, self._role(system, obstacles, members)[1].values()) == 2 and float(
                predicted[1]) > 0.0:
            a.j = 2  # rules 14, 17(c): not to port for a head-on or crossing vessel - it may turn to starboard
        elif good[0] != good[1]:
            a.j = 2 if good[1] else 1
        elif good[0]:
            a.j = 2 if to_starboard <= to_port + self.p.tie_band_rad else 1
        else:
            a.j = 2 if predicted[1] >= predicted[0] else 1
        a.course = starboard if a.j == 2 else port
        for enc in a.encounters.values():
            enc.critical_mode = True
            enc.turn = a.turn
        t_cpa = max(cpa(system, obstacles[n])[0] for n in members)
        a.hold_until = max(a.hold_until, t + t_cpa + self.p.critical_extra_hysteresis_s)

    def finish(self, t: float) -> None:
        if self.active is not None:
            for enc in self.active.encounters.values():
                if enc.t_out is None:
                    enc.t_out = round(t, 6)


def course_to(system: Body, point: tuple[float, float]) -> float:
    return math.atan2(point[1] - system.east_m, point[0] - system.north_m)
