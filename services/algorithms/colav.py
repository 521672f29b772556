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
  formation was still accelerating) a new turn to the edge begins. With a wanted passing distance
  delta (5.28, "tangent"), a held course wider than the edge nearest the route by twice that margin
  is turned back to the margin outside it: the path's turn on R_c had put the formation out beyond
  the edge it last saw, and delta was passed 6-14 m wide.
* The role (5.17)-(5.24), with rule 13(b)'s bearing deciding overtaking in (5.24)'s sector
  (caa.encounter_role): a vessel crossing at a fine angle is a crossing vessel, not one overtaken.
  During a waypoint turn it is judged on the next leg's course, which a stand-on formation keeps.
* Critical mode (5.26-5.27): the obstacle is within d_critical and what the formation is told to do
  - the held course, the stand-on course, the route - or what it does (its velocity: still turning
  into the cone while the command is already the edge) leads into the cone (standing on or being
  overtaken, and on collision course by the CPA: rule 17(a)(i)); or, standing on or being
  overtaken, the give-way vessel has held its course and speed for `stand_on_watch_s`, its CPA is
  less than `stand_on_tcpa_s` away and the formation still leads into its cone (COLREG rule
  17(a)(ii): act once it is apparent the give-way vessel does not); or the obstacle is already within
  d_critical when CA mode is entered (found late). Then the nearest edge with the critical safety
  angle; a crossing or head-on vessel that joins a critical turn to port chooses it again (starboard).
  A held critical course that leads in is turned on along its side, or once over to the other side
  where the predicted motion keeps the cpa margin there and not on its own.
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
  overtaken or static obstacle becomes a starboard one when such a vessel takes part or joins, or is
  still out of reach but will be met while the formation goes round (`_crossing_next`, rule 2).
* Slower instead of a turn (rule 8(e)): for a vessel to give way to whose way out to starboard is more
  than 90 deg off, or is predicted to pass closer than the distance the cone guards at d_ca by more than
  the cpa margin, the course is held at `slow_down_mps` where the predicted motion passes it at that
  distance (`Sight.slowed`); the one speed this method commands.
* Standing on or overtaken, "on collision course" is a d_CPA inside the safe range
  (`stand_on_margin_m`), and rule 17(a)(ii)'s critical mode before d_critical needs a way out that is an
  action (a course change over `give_way_change_deg`).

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
from typing import Literal

from usvcosim.contracts.base import ColregsRole, Turn
from usvcosim.services.algorithms.angles import wrap_pi
from usvcosim.services.algorithms.caa import (
    ROLE_PRIORITY,
    Body,
    MergedCone,
    cpa,
    encounter_role,
    sightline,
    turning_edge,
    vision_cone,
)
from usvcosim.services.algorithms.colav_geometry import ColavParameters, Sight, distance, edges
from usvcosim.services.algorithms.colav_method import Encounter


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
    speed: float | None = None  # the speed to sail at; None: U_d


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
    #: per obstacle, since when its course and speed are what they are now (rule 17(a)(ii)): (t, course, speed)
    watch: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    side_changed: bool = False  # a held critical course went over to the other side once already
    speed: float | None = None  # rule 8(e): the course held at this speed (`Sight.slowed`); None: U_d

    @property
    def turn(self) -> Turn:
        return TURNS[self.j]

    def steer(self, j: int | None, course: float | None) -> None:
        """Follow edge j (None: keep course or to the route) on `course`; each encounter logs the new turn."""
        self.j, self.course = j, course
        for enc in self.encounters.values():
            enc.turn = self.turn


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


@dataclass
class Colav:
    p: ColavParameters
    active: _Active | None = None
    log: list[Encounter] = field(default_factory=list)
    left_at: dict[str, float] = field(default_factory=dict)  # obstacle -> when CA mode for it was left
    sight: Sight = field(init=False)  # the cones and the way out (algorithms.colav_geometry)
    #: this step's course the formation is steadying on: the next leg's during a waypoint turn, else None
    intended: float | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        self.sight = Sight(self.p)

    # --- roles and the encounter log ---------------------------------------------------------------
    def own_course(self, system: Body) -> float:
        """The course the roles are judged by and a stand-on formation keeps: the one it is steadying on.
        During a waypoint turn the next leg's (rules 13-17 speak of the vessels' courses; mid-turn, a
        head-on vessel on the next leg was classed stand-on and the mid-turn heading held), else its own."""
        return system.course if self.intended is None else self.intended

    def _role(self, system: Body, obstacles: dict[str, Body], members: list[str]
              ) -> tuple[ColregsRole, dict[str, ColregsRole]]:
        """The one role applied to all members (ROLE_PRIORITY), and each member's own, judged on `own_course`."""
        speed = self.sight.speed(system)
        if self.intended is not None:
            system = system.on_course(self.intended)
        roles = {n: encounter_role(system, obstacles[n], self.p.static_speed_mps, speed) for n in members}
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
             turning: bool = False, following: float | None = None, leg_course: float | None = None) -> Decision:
        """`turning`: the formation's path is on an inscribed circle of a CA manoeuvre (6.60);
        `following`: the angle of the straight CA segment it follows, when it does; `leg_course`: the
        course of the leg its route is turning onto, while on a waypoint's circle (`own_course`)."""
        self.intended = leg_course
        near = [n for n, o in obstacles.items() if self.sight.reachable(system, o)]
        if self.active is None:
            return self._maybe_enter(t, system, desired_course, obstacles, near)
        if self.active.course is not None and following is not None and not turning and abs(
                wrap_pi(following - self.active.course)) < self.p.retarget_margin_rad:
            self.active.course = following  # the circle ended on the edge it last saw: hold what is followed
        return self._continue(t, system, desired_course, obstacles, near, turning)

    # --- entering (5.12) ---------------------------------------------------------------------------
    def _maybe_enter(self, t: float, system: Body, course: float, obstacles: dict[str, Body],
                     near: list[str]) -> Decision:
        def allowed(n: str) -> bool:  # hysteresis on re-entry, unless it is critically close on collision course
            left = self.left_at.get(n)
            if left is None or t - left >= self.p.reentry_delay_s:
                return True
            return (distance(system, obstacles[n]) <= self.p.d_critical_m
                    and bool(self.sight.leads_in(system, obstacles, [n], system.course, False, speed=system.speed)))

        near = [n for n in near if allowed(n)]
        merged = self.sight.threat(system, obstacles, near, course)
        if merged is None:
            return Decision()
        members = [near[i] for i in merged.members]
        primary = min(members, key=lambda n: distance(system, obstacles[n]))
        role, roles = self._role(system, obstacles, members)
        j = _starboard_for_crossing(turning_edge(role, edges(merged), system.course, self.p.tie_band_rad,
                                                 self.p.epsilon_overtake_rad), roles.values())
        free: dict[int, float] = {}  # the way out to each side (1 port, 2 starboard), found once
        if j is not None:  # rule 2 (good seamanship): not round the far side of several cones if the other side is near
            intervals = self.sight.intervals(system, obstacles, members, False, course)
            free = {s: self.sight.free(system, obstacles, members, course, s, False, intervals) for s in (1, 2)}
            way, other = abs(wrap_pi(free[j] - course)), abs(wrap_pi(free[3 - j] - course))
            if way > math.pi / 2 and other < way:  # still not to port for a crossing or head-on vessel
                j = _starboard_for_crossing(3 - j, roles.values())
        t_cpa = max(cpa(system, obstacles[n])[0] for n in members)  # (5.29): hysteresis time
        if j == 1 and role in ("overtaking", "static") and self._crossing_next(system, obstacles, members, t_cpa):
            # rule 2: going round to port, the formation would meet a crossing or head-on vessel it sees but
            # cannot reach yet while still turned to port (rules 14, 15, 17(c)): round the starboard side,
            # where that way out is within 90 deg of the course
            if abs(wrap_pi(free[2] - course)) <= math.pi / 2:
                j = 2
        hold = self.own_course(system) if role == "stand-on" else None  # (5.23): keep course; overtaken: keep on
        slow = None
        if self._slows_for(role, j):
            slow = self._slow_instead(system, obstacles, near, free[2])
        if slow is not None:
            j, hold = None, system.course
        self.active = _Active(members, role, j, None if j is not None else hold, t + t_cpa, False, primary,
                              speed=slow)
        self._join(t, members, roles)
        if min(distance(system, obstacles[n]) for n in members) <= self.p.d_critical_m:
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
        joining = [n for n in self.sight.leads_in(system, obstacles, near, doing, a.critical, speed=a.speed)
                   if n not in a.members]
        if joining:
            a.members += joining
            role, roles = self._role(system, obstacles, a.members)
            self._join(t, joining, roles)
            if a.j is None and not a.critical and ROLE_PRIORITY.index(role) < ROLE_PRIORITY.index(a.role):
                merged = self.sight.threat(system, obstacles, a.members, doing)
                a.role = role
                edge = turning_edge(role, edges(merged), system.course, self.p.tie_band_rad,
                                    self.p.epsilon_overtake_rad) if merged else None
                j = _starboard_for_crossing(edge, roles.values())
                a.steer(j, None if j is not None else (self.own_course(system) if role == "stand-on" else None))
            elif a.j == 1 and not a.critical and _starboard_for_crossing(1, [roles[n] for n in joining]) == 2:
                # a crossing or head-on vessel joined a turn to port: to starboard instead, where that way
                # out is within 90 deg of the course (rule 2, as at entry: not a sharp turn across the
                # obstacle the formation is already going round)
                intervals = self.sight.intervals(system, obstacles, a.members, False, course)
                way = self.sight.free(system, obstacles, a.members, course, 2, False, intervals)
                held = a.course if a.course is not None else system.course
                stay, turn = self.sight.predicted_clearance(system, [obstacles[n] for n in a.members], [held, way])
                # ... and where the predicted motion says that way keeps the cpa margin, or keeps more than going
                # on (rule 2: not between a vessel crossing from starboard and the one being overtaken)
                if abs(wrap_pi(way - system.course)) <= math.pi / 2 and float(turn) >= min(
                        self.p.cpa_margin_m, float(stay)):
                    a.steer(2, None)
            elif a.j == 1 and a.critical and _starboard_for_crossing(1, [roles[n] for n in joining]) == 2:
                # in critical mode too (rules 14, 15, 17(c)): the nearest way out again, now with a crossing or
                # head-on vessel taking part - to starboard unless the predicted motion says it touches (5.27)
                self._enter_critical(t, system, obstacles, a.members)
            a.hold_until = max(a.hold_until, t + max(cpa(system, obstacles[n])[0] for n in joining))
        members = a.members
        if a.speed is not None and (a.j is not None or a.course is None or not self.sight.slowed(
                system, obstacles, sorted(set(near) | set(members)), a.course, self.p.cpa_margin_m)):
            # the course held at the slower speed, judged again every step (the vessel manoeuvred, another came
            # within reach): kept while it keeps the cpa margin from every one, else the starboard turn
            a.speed = None
            if a.j is None:
                a.steer(2, None)
        why = None if a.critical else self._critical_now(t, system, obstacles, members, course)
        if why is not None:
            self._enter_critical(t, system, obstacles, members, act=why == "apparent")
        intervals = self.sight.intervals(system, obstacles, members, a.critical, course)
        if a.j is not None:
            # while the entry circle turns (6.60) the course follows the cone: the first free course from
            # the route on side j; then it is held, and turned again only when it leads into a cone (the
            # target manoeuvred, another joined, the formation's speed changed). A critical course is held
            # from the start: sought from the route every step, it jumped across the gaps between cones as
            # they opened and closed (-45 to 175 deg in 20 s) while the formation was still turning
            if (turning or a.course is None) and not (a.critical and a.course is not None):
                target = self.sight.free(system, obstacles, members, course, a.j, a.critical, intervals)
                if a.course is not None and abs(wrap_pi(target - course)) < 1e-9 and not self.sight.turn_back_clear(
                        system, obstacles, members, course, a.course, intervals, a.critical):
                    # the route is clear, but only on the far side of the cone: going back to it would cross
                    # the obstacle's path ahead of it (5.13)-(5.15) - keep to side j
                    target = self.sight.free(system, obstacles, members, a.course, a.j, a.critical, intervals)
                a.course = target
                slow = self._slow_instead(system, obstacles, near, target) if not a.critical and self._slows_for(
                    a.role, a.j) else None
                if slow is not None:
                    a.speed = slow
                    a.steer(None, system.course)
            elif self.sight.leads_in(system, obstacles, members, a.course, a.critical, self.p.retarget_margin_rad):
                a.course = self.sight.free(system, obstacles, members, a.course, a.j, a.critical, intervals)
                if a.critical and not a.side_changed:
                    self._other_side_if_safer(system, obstacles, members, sorted(obstacles), intervals)
            elif self.p.min_distance_m > 0.0 and self.p.min_distance_method == "tangent" and not a.critical:
                # a wanted passing distance delta (5.28): the held course turned back towards the edge nearest the
                # route, to the retarget margin outside it, when it is wider than that by twice the margin (the
                # path's turn on R_c put the formation out beyond the edge it last saw)
                nearest = self.sight.free(system, obstacles, members, course, a.j, False, intervals)
                sign = 1.0 if a.j == 2 else -1.0
                if sign * wrap_pi(a.course - nearest) > 2.0 * self.p.retarget_margin_rad:
                    a.course = wrap_pi(nearest + sign * self.p.retarget_margin_rad)
        # leaving (5.13)-(5.15) once the CPA hysteresis (5.29) has run out: the desired course is clear of
        # every cone by the margin, and turning back to it from the course held crosses none (5.14)
        if a.j is not None and a.course is not None:
            clear = self.sight.turn_back_clear(system, obstacles, members, course, a.course, intervals, a.critical)
        else:
            clear = not self.sight.leads_in(system, obstacles, members, course, a.critical, -self.p.exit_margin_rad)
        # out of reach on the route it would take again (a formation running beside a faster vessel it gives
        # way to has no CPA on its own course; it left, turned back across that vessel's bow and met it 28 m off)
        back = system.on_course(course)
        far = all(not self.sight.reachable(back, obstacles[n]) for n in members)
        if t >= a.hold_until and (clear or far):
            for enc in a.encounters.values():
                enc.t_out = round(t, 6)
            for n in members:
                self.left_at[n] = t
            self.active = None
            return Decision()
        primary = vision_cone(system, obstacles[a.primary],
                              self.sight.alpha(system, obstacles[a.primary], a.critical), self.sight.speed(system))
        t_cpa, _ = cpa(system, obstacles[a.primary])
        return Decision(True, a.critical, a.course, a.primary, a.role, a.turn, primary.safety_angle,
                        primary.distance_m, t_cpa, a.speed)

    def _critical_now(self, t: float, system: Body, obstacles: dict[str, Body], members: list[str],
                      route: float) -> Literal["within", "apparent"] | None:
        """(5.26): an obstacle within d_critical that the formation leads into the cone of - by what it is
        commanded to do now (the held course, the stand-on course, the route) or by what it does (its
        velocity: during the entry turn the command is already the cone's edge while the formation still
        heads into the cone, and a target that closes meanwhile was met with the nominal safety angle) -
        and, standing on or being overtaken, on collision course by the CPA too (rule 17(a)(i) keeps course
        and speed for a vessel that would pass clear; turned for one 93 m off, the formation met it as it
        gave way by the rules) - closer than stand_on_margin_m, the safe range (one that would pass 35-45 m
        off was let pass there); or,
        standing on or being overtaken, the other vessel's course and speed unchanged for stand_on_watch_s
        (or the CPA nearer than a 90 deg turn takes) while the formation still leads into its cone and the
        CPA is less than stand_on_tcpa_s away (rule 17(a)(ii): act once it is apparent that the give-way
        vessel is not taking action). Which of the two: "within" (d_critical) or "apparent"; None: neither."""
        a = self.active
        assert a is not None
        doing = a.course if a.course is not None else route
        margin = self.p.retarget_margin_rad
        commanded = self.sight.leads_in(system, obstacles, members, doing, False, margin, a.speed)
        # what it does, against the cone of alpha_o (or of delta's angle where that is smaller, 5.31): a cone
        # widened for a wanted passing distance has its edge far out, and the formation sails along it
        vn, ve = system.velocity_north, system.velocity_east
        moving = [n for n in members if sightline(system, obstacles[n], min(
            self.p.alpha_o_rad, self.sight.alpha(system, obstacles[n], False))).leads_in(vn, ve, margin)]
        for n in members:
            o = obstacles[n]
            unchanged = self._unchanged_for(t, n, o)
            if n not in commanded and n not in moving:
                continue
            within = distance(system, o) <= self.p.d_critical_m
            if a.role not in ("stand-on", "overtaken"):
                if within:
                    return "within"
                continue
            t_cpa, d_cpa = cpa(system, o)
            on_course = d_cpa <= system.radius_m + o.radius_m + self.p.stand_on_margin_m
            if within and on_course:
                return "within"
            if n in commanded:
                # watched long enough - or no longer: the CPA is nearer than a 90 deg turn on R_c takes (6.58),
                # the last moment the action can still be made in full (a fast vessel found late)
                apparent = unchanged >= self.p.stand_on_watch_s or t_cpa <= self.turn_90_s
                if 0.0 < t_cpa <= self.p.stand_on_tcpa_s and on_course and apparent:
                    return "apparent"
        return None

    def _crossing_next(self, system: Body, obstacles: dict[str, Body], members: list[str], t_cpa: float) -> bool:
        """A crossing or head-on vessel (CROSSING_ROLES) not among `members` whose CPA, within the passing
        distance the alpha_o cone guards at d_ca (`Sight.guarded_m`), comes before the members' CPA
        `t_cpa` plus t_ca_s: met while the formation is still going round them."""
        speed = self.sight.speed(system)
        for n, o in obstacles.items():
            if n in members:
                continue
            t_o, d_o = cpa(system, o)
            if (0.0 < t_o <= t_cpa + self.p.t_ca_s and d_o <= self.sight.guarded_m
                    and encounter_role(system, o, self.p.static_speed_mps, speed) in CROSSING_ROLES):
                return True
        return False

    def _slows_for(self, role: ColregsRole, j: int | None) -> bool:
        """Whether rule 8(e)'s slower speed may stand in for this turn: one to starboard for a vessel to give
        way to, with slow_down_mps set."""
        return j == 2 and role == "give-way" and self.p.slow_down_mps > 0.0

    def _slow_instead(self, system: Body, obstacles: dict[str, Body], near: list[str], way: float) -> float | None:
        """Rule 8(e): a speed to hold the course at instead of the starboard turn to `way` (`_slows_for`), where
        `Sight.slowed` says that passes every obstacle within reach and the turn is more than 90 deg (a vessel
        from abaft the beam, faster than the formation: turned 120 deg to pass astern of it, the formation
        turned into its path, 8.6 m off) or is predicted to pass closer than `Sight.passing_wanted` by more
        than the cpa margin (the prediction's own error: a faster vessel from 70 deg on the bow was passed
        70 m off centre to centre, in critical mode). None: turn."""
        if not near:
            return None
        if abs(wrap_pi(way - system.course)) <= math.pi / 2:  # the common case first: a turn that does not fall short
            others = [obstacles[n] for n in near]
            turned = float(self.sight.predicted_clearance(system, others, [way])[0])
            if turned + self.p.cpa_margin_m >= self.sight.passing_wanted(system, others):
                return None
        return self.p.slow_down_mps if self.sight.slowed(system, obstacles, near, system.course) else None

    @property
    def turn_90_s(self) -> float:
        """How long the formation takes to turn 90 deg on its path's circle R_c at U_d (6.58)."""
        return self.sight.turn_90_s

    def _unchanged_for(self, t: float, name: str, o: Body) -> float:
        """How long obstacle `name` has held its course and speed, within give_way_change_deg and
        give_way_change_mps of what they were when the watch began (rule 17(a)(ii)'s observation)."""
        a = self.active
        assert a is not None
        since = a.watch.get(name)
        if since is None or abs(wrap_pi(o.course - since[1])) > self.p.give_way_change_rad or abs(
                o.speed - since[2]) > self.p.give_way_change_mps:
            a.watch[name] = (t, o.course, o.speed)
            return 0.0
        return t - since[0]

    def _other_side_if_safer(self, system: Body, obstacles: dict[str, Body], members: list[str], around: list[str],
                             intervals: list[MergedCone]) -> None:
        """A held critical course that led in was turned on to the next free course on its side. Where the
        predicted motion says that course does not keep the cpa margin, and the way out on the other side
        (5.27's choice made again) does, by at least one margin more, go over, once. On its side the next
        free course had run along the edge of a slow target's critical cone and touched it. The gain of a
        margin is the prediction's own error: a 5 m gain went into a vessel predicted 35 m off, and hit.
        `around` is every obstacle tracked, members or not: the other side must lead into none of their
        cones and keep the margin from all of them."""
        a = self.active
        assert a is not None and a.j is not None and a.course is not None
        other = self.sight.free(system, obstacles, members, system.course, 3 - a.j, True, intervals)
        keep, over = self.sight.predicted_clearance(system, [obstacles[n] for n in around], [a.course, other])
        margin = self.p.cpa_margin_m
        clear = not self.sight.leads_in(system, obstacles, around, other, False, 1e-6)
        if float(keep) < margin <= float(over) - float(keep) and clear:
            a.side_changed = True
            a.steer(3 - a.j, other)

    def _enter_critical(self, t: float, system: Body, obstacles: dict[str, Body], members: list[str],
                        act: bool = False) -> None:
        """(5.27): the nearest way out of the critical cones from the current course (starboard within
        the tie band), among the ways out that the predicted motion says keep the cpa margin. `act` (rule
        17(a)(ii)'s action, before d_critical): only where that way out is an action, a change of course
        larger than give_way_change_deg (what the formation counts as action by another vessel): a way out on
        the course sailed changes nothing but locks it as the critical course held (a stand-on formation went
        critical 294 m from a vessel turning late towards it, held its course as the way out, and turned only
        12 s before it hit). Within d_critical the locked course is still turned on where it leads in, and a
        vessel overtaking from the quarter, whose wide cone no course clears, was met that way."""
        a = self.active
        assert a is not None
        intervals = self.sight.intervals(system, obstacles, members, True, system.course)
        chi = system.course
        port = self.sight.free(system, obstacles, members, chi, 1, True, intervals)
        starboard = self.sight.free(system, obstacles, members, chi, 2, True, intervals)
        to_port, to_starboard = abs(wrap_pi(port - chi)), abs(wrap_pi(starboard - chi))
        # with a head-on or crossing vessel taking part, starboard (below); else a side whose course clears the
        # critical cones and keeps the cpa margin in the predicted motion (the turn on R_c) beats one that does
        # not; of two that do, the nearer (5.27); of two that do not (an obstacle faster than the formation, a
        # turn too long for the time left), the one with the more predicted clearance
        others = [obstacles[n] for n in members]
        predicted = self.sight.predicted_clearance(system, others, [port, starboard])
        good = [not self.sight.leads_in(system, obstacles, members, c, True, 1e-6) and float(m) >= self.p.cpa_margin_m
                for c, m in zip((port, starboard), predicted, strict=True)]
        margin = self.p.cpa_margin_m
        port_only = float(predicted[0]) >= margin > float(predicted[1])  # port keeps the margin, starboard not
        if _starboard_for_crossing(1, self._role(system, obstacles, members)[1].values()) == 2 and float(
                predicted[1]) > 0.0 and not port_only and to_starboard <= math.pi / 2:
            # rules 14, 17(c): not to port for a head-on or crossing vessel - it may turn to starboard - unless the
            # prediction says starboard touches, or port keeps the cpa margin and starboard does not (a crossing
            # vessel found late was met with 5.6 m predicted and hit), and within 90 deg (rule 2, as at a join:
            # a starboard turn round to the reverse course went between two crossing vessels and touched both)
            side = 2
        elif good[0] != good[1]:
            side = 2 if good[1] else 1
        elif good[0]:
            side = 2 if to_starboard <= to_port + self.p.tie_band_rad else 1
        else:
            side = 2 if predicted[1] >= predicted[0] else 1
        way = starboard if side == 2 else port
        if act and abs(wrap_pi(way - chi)) <= self.p.give_way_change_rad:
            return  # no action: not critical (yet)
        a.critical, a.speed = True, None
        a.steer(side, way)
        for enc in a.encounters.values():
            enc.critical_mode = True
        t_cpa = max(cpa(system, obstacles[n])[0] for n in members)
        a.hold_until = max(a.hold_until, t + t_cpa + self.p.critical_extra_hysteresis_s)


def course_to(system: Body, point: tuple[float, float]) -> float:
    return math.atan2(point[1] - system.east_m, point[0] - system.north_m)
