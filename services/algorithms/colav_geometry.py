"""The geometry COLAV decides with (thesis 5.2-5.7), for one set of its parameters: the obstacles' cones
and sight lines, whether a course leads into them, which obstacles are in reach, and the search for the
way out of the merged cones - the first free course on a side, never past the reverse of the
formation's course, checked against the predicted motion where the cone's straight-line view cannot
tell (algorithms.prediction). The mode machine that asks these questions is algorithms.colav.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from usvcosim.contracts.colav import Colav as ColavSection
from usvcosim.contracts.scenario import Mission, Trajectory
from usvcosim.services.algorithms.angles import wrap_pi, wrap_pi_array
from usvcosim.services.algorithms.caa import (
    Body,
    Cone,
    MergedCone,
    Sightline,
    cpa,
    encounter_role,
    leading_in,
    merge_cones,
    min_distance_safety_angle,
    sightline,
    vision_cone,
)
from usvcosim.services.algorithms.prediction import predicted_clearance


@dataclass(frozen=True)
class ColavParameters:
    """COLAV's parameters in radians: the scenario's `[colav]` section (contracts.colav.Colav, the one
    place of their defaults and meaning) with the mission's speed and the inscribed circles' radius,
    converted once by `of`."""

    d_ca_m: float
    d_critical_m: float
    alpha_o_rad: float
    alpha_critical_rad: float
    min_distance_m: float  # delta; > 0 enables (5.28)-(5.31)
    min_distance_method: str
    epsilon_overtake_rad: float
    tie_band_rad: float
    static_speed_mps: float
    critical_extra_hysteresis_s: float
    speed_mps: float  # U_d, the formation's commanded speed (compensation 5.7, collision-course tests)
    t_ca_s: float
    give_way_early: bool  # rule 16: a vessel to give way to, avoided beyond d_ca (Sight.reachable)
    cpa_margin_m: float  # d_CPA below R_system + R_obstacle + this: on collision course by the CPA
    stand_on_tcpa_s: float
    stand_on_watch_s: float
    stand_on_margin_m: float  # standing on: on collision course when d_CPA < radii + this (rule 17)
    give_way_change_rad: float
    give_way_change_mps: float
    exit_margin_rad: float
    reentry_delay_s: float
    retarget_margin_rad: float
    turn_radius_m: float  # R_c (6.58): the formation's path turns on this circle
    predict_turn_rad: float  # a course needing a larger turn is checked against the motion
    predict_horizon_s: float
    predict_step_s: float = 1.0  # the prediction's sampling (not a scenario value)
    slow_down_mps: float = 0.0  # rule 8(e): the lowest speed slowed to for a vessel to give way to; 0: course only
    slow_down_decel_mps2: float = 0.25  # how fast it slackens (Sight.slowed's prediction)

    @classmethod
    def of(cls, c: ColavSection, speed_mps: float, turn_radius_m: float) -> ColavParameters:
        """From a scenario's `[colav]`, its mission speed U_d (6.32) and R_c (6.58)."""
        return cls(
            d_ca_m=c.d_ca_m, d_critical_m=c.d_critical_m, alpha_o_rad=math.radians(c.alpha_o_deg),
            alpha_critical_rad=math.radians(c.alpha_critical_deg), min_distance_m=c.min_distance_m,
            min_distance_method=c.min_distance_method, epsilon_overtake_rad=math.radians(c.epsilon_overtake_deg),
            tie_band_rad=math.radians(c.tie_band_deg), static_speed_mps=c.static_speed_mps,
            critical_extra_hysteresis_s=c.critical_extra_hysteresis_s, speed_mps=speed_mps, t_ca_s=c.t_ca_s,
            give_way_early=c.give_way_early, cpa_margin_m=c.cpa_margin_m, stand_on_tcpa_s=c.stand_on_tcpa_s,
            stand_on_watch_s=c.stand_on_watch_s, stand_on_margin_m=c.stand_on_margin_m,
            give_way_change_rad=math.radians(c.give_way_change_deg),
            give_way_change_mps=c.give_way_change_mps,
            exit_margin_rad=math.radians(c.exit_margin_deg), reentry_delay_s=c.reentry_delay_s,
            retarget_margin_rad=math.radians(c.retarget_margin_deg), turn_radius_m=turn_radius_m,
            predict_turn_rad=math.radians(c.predict_turn_deg), predict_horizon_s=c.predict_horizon_s,
            slow_down_mps=c.slow_down_mps, slow_down_decel_mps2=c.slow_down_decel_mps2)

    @classmethod
    def defaults(cls, **changes: Any) -> ColavParameters:
        """The scenario's defaults (an empty `[colav]`, the mission's default speed and R_c), with `changes`."""
        return replace(cls.of(ColavSection(), Mission().speed_mps, Trajectory().inscribed_radius_m), **changes)


def distance(a: Body, b: Body) -> float:
    return math.hypot(b.north_m - a.north_m, b.east_m - a.east_m)


def edges(m: MergedCone) -> Cone:
    return Cone(m.port, m.starboard, 0.0, 0.0, 0.0)


def inside(course: float, intervals: list[MergedCone], margin: float = 0.0) -> MergedCone | None:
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
        m = inside(c, intervals)
        if m is None:
            return c
        c = m.starboard if j == 2 else m.port
    return c


@dataclass(frozen=True)
class Sight:
    """The cones and the way out for COLAV's parameters `p`."""

    p: ColavParameters

    def alpha(self, system: Body, obstacle: Body, critical: bool) -> float:
        """The cone's safety angle: in critical mode alpha_critical for an obstacle within d_critical (5.26-5.27;
        a member farther off, met early, had a cone 52.5 deg wide 600 m away), else alpha_o or delta's."""
        if critical and distance(system, obstacle) <= self.p.d_critical_m:
            return self.p.alpha_critical_rad
        if self.p.min_distance_m > 0.0:
            return min_distance_safety_angle(self.p.min_distance_m, system, obstacle, self.p.min_distance_method)
        return self.p.alpha_o_rad

    def speed(self, system: Body) -> float:
        return max(self.p.speed_mps, 0.5)

    def cones(self, system: Body, obstacles: dict[str, Body], names: list[str], critical: bool
               ) -> dict[str, Cone]:
        speed = self.speed(system)
        return {n: vision_cone(system, obstacles[n], self.alpha(system, obstacles[n], critical), speed)
                for n in names}

    def sightlines(self, system: Body, obstacles: dict[str, Body], names: list[str], critical: bool
                    ) -> list[Sightline]:
        return [sightline(system, obstacles[n], self.alpha(system, obstacles[n], critical)) for n in names]

    def leads_in(self, system: Body, obstacles: dict[str, Body], names: list[str], course: float,
                  critical: bool, margin: float = 0.0, speed: float | None = None) -> list[str]:
        """The obstacles that sailing `course` (at the commanded speed) leads into the cone of."""
        u = self.speed(system) if speed is None else speed
        vn, ve = u * math.cos(course), u * math.sin(course)
        return [n for n, line in zip(names, self.sightlines(system, obstacles, names, critical), strict=True)
                if line.leads_in(vn, ve, margin)]

    def turn_s(self, angle: float) -> float:
        """How long the formation takes to turn `angle` on its path's circle R_c at U_d (6.58)."""
        return angle * self.p.turn_radius_m / max(self.p.speed_mps, 0.5)

    @property
    def turn_90_s(self) -> float:
        return self.turn_s(0.5 * math.pi)

    def reachable(self, system: Body, o: Body) -> bool:
        """Within d_ca, or (beyond the thesis) its CPA closer than t_ca_s on collision course, or `early`."""
        if distance(system, o) <= self.p.d_ca_m:
            return True
        at_cpa = cpa(system, o)
        t_cpa, d_cpa = at_cpa
        if 0.0 < t_cpa <= self.p.t_ca_s and d_cpa <= system.radius_m + o.radius_m + self.p.cpa_margin_m:
            return True
        return self.early(system, o, at_cpa)

    @property
    def guarded_m(self) -> float:
        """The passing distance the cone of alpha_o guards at d_ca: d_ca sin alpha_o (132 m by default)."""
        return self.p.d_ca_m * math.sin(self.p.alpha_o_rad)

    def early(self, system: Body, o: Body, at_cpa: tuple[float, float] | None = None) -> bool:
        """Rule 16 (early and substantial action): a vessel to give way to (give-way, head-on) whose CPA is
        nearer than the passing distance the cone of alpha_o guards at d_ca (d_ca sin alpha_o) and less than
        t_ca_s plus the turn to that cone's starboard edge away (on R_c at U_d, 6.58; 90 deg at most): the
        time left a target on collision course (t_ca_s), once the turn is made. Both with alpha_o, whatever
        delta: where an obstacle is met does not depend on the passing distance wanted from it.

        Found at d_ca, a vessel crossing from starboard at a combined 7 m/s left 46 s, the ~84 deg turn to
        its edge ~37 s: the turn to pass astern was predicted unsafe, and the course held crossed ahead of it
        (rule 15) 43 m off. `at_cpa`: cpa(system, o) where the caller has it."""
        if not self.p.give_way_early:
            return False
        t_cpa, d_cpa = at_cpa if at_cpa is not None else cpa(system, o)
        if not 0.0 < t_cpa <= self.p.t_ca_s + self.turn_90_s:
            return False
        if d_cpa > self.guarded_m:
            return False
        if encounter_role(system, o, self.p.static_speed_mps, self.speed(system)) not in ("give-way", "head-on"):
            return False
        edge = vision_cone(system, o, self.p.alpha_o_rad, self.speed(system)).starboard
        turn = min(max(wrap_pi(edge - system.course), 0.0), 0.5 * math.pi)
        return t_cpa <= self.p.t_ca_s + self.turn_s(turn)

    def intervals(self, system: Body, obstacles: dict[str, Body], names: list[str], critical: bool,
                   reference: float) -> list[MergedCone]:
        cones = self.cones(system, obstacles, names, critical)
        return merge_cones(list(cones.values()), reference, system.radius_m) if names else []

    def compensated(self, system: Body, obstacles: dict[str, Body], names: list[str], m: MergedCone) -> bool:
        """Whether merged cone `m`'s interval between compensated edges (5.10) is a set of courses that lead
        in: it holds one obstacle slower than the formation (Assumption 5.1, the triangle of 5.5 with one
        solution). For obstacles all faster, the interval is no such set - a course inside it may lead away
        from every one (the target past its closest point and drawing ahead), and only their sight lines
        (5.12a seen from the obstacle, `leads_in`) tell."""
        speed = self.speed(system)
        return any(obstacles[names[i]].speed < speed for i in m.members)

    def threat(self, system: Body, obstacles: dict[str, Body], near: list[str], course: float
                ) -> MergedCone | None:
        """The merged cone `course` leads into: into an obstacle's cone, or into a gap too narrow for the
        formation (5.6) - the interval only where it is one of courses that lead in (`compensated`)."""
        hit = self.leads_in(system, obstacles, near, course, critical=False)
        for m in self.intervals(system, obstacles, near, False, course):
            if any(near[i] in hit for i in m.members) or (
                    edges(m).contains(course) and self.compensated(system, obstacles, near, m)):
                return m
        return None

    def free(self, system: Body, obstacles: dict[str, Body], members: list[str], start: float, j: int,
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
        if self.within(system, edge, j) and not self.leads_in(system, obstacles, members, edge, critical, 1e-6):
            if abs(wrap_pi(edge - system.course)) <= self.p.predict_turn_rad:
                return edge  # an edge of (5.10), outside the cone, a turn the cone's straight-line view holds for
        else:
            c = None
            origin = start
            for alpha in dict.fromkeys([self.p.alpha_critical_rad if critical else self.p.alpha_o_rad,
                                        self.p.alpha_o_rad]):
                c = self.sweep(system, obstacles, members, origin, j, alpha)
                if c is not None:
                    break
        courses = [start, *self.trials(system, start, j)]
        clearance = self.predicted_clearance(system, [obstacles[n] for n in members],
                                             courses if c is None else [*courses, c])  # one pass, c last
        best = int(np.argmax(clearance[:len(courses)]))
        if c is None:
            return courses[best]
        return c if float(clearance[-1]) >= min(float(clearance[best]), self.p.cpa_margin_m) else courses[best]

    def predicted_clearance(self, system: Body, others: list[Body], courses: list[float]) -> np.ndarray:
        """prediction.predicted_clearance with this COLAV's U_d, R_c and horizon."""
        return predicted_clearance(system, others, courses, self.speed(system), self.p.turn_radius_m,
                                   self.p.predict_horizon_s, self.p.predict_step_s)

    def passing_wanted(self, system: Body, others: list[Body]) -> float:
        """The clearance (edge to edge) a manoeuvre for a vessel to give way to is judged by: the distance
        the cone of alpha_o guards at d_ca (`guarded_m`) centre to centre, or delta from the obstacle's edge
        where a passing distance is wanted (5.28)."""
        r_o = max(o.radius_m for o in others)
        centre = self.p.min_distance_m + r_o if self.p.min_distance_m > 0.0 else self.guarded_m
        return centre - system.radius_m - r_o

    def slowed(self, system: Body, obstacles: dict[str, Body], names: list[str], course: float,
               wanted: float | None = None) -> bool:
        """Rule 8(e): whether holding `course` at slow_down_mps passes every obstacle of `names` with a
        clearance of `wanted` by the predicted motion (slackening at slow_down_decel_mps2); by default the distance
        the cone of alpha_o guards at d_ca (`guarded_m`, as `early`), centre to centre, or delta from the
        obstacle's edge where a passing distance is wanted (5.28). Not the cone
        itself: for a vessel faster than the formation it is wider than the passing distance it guards (a
        course at 1.5 m/s predicted 153 m off led into it)."""
        lowest = self.p.slow_down_mps
        if lowest <= 0.0 or lowest >= self.p.speed_mps or not names:
            return False
        others = [obstacles[n] for n in names]
        if wanted is None:
            wanted = self.passing_wanted(system, others)
        # slackening at a constant rate from its speed now, the formation is, once at the lower speed, as far
        # ahead on its course as one at that speed started (u - lowest)^2 / 2a ahead of it
        ahead = max(system.speed - lowest, 0.0) ** 2 / (2.0 * self.p.slow_down_decel_mps2)
        start = Body(system.north_m + ahead * math.cos(course), system.east_m + ahead * math.sin(course),
                     system.velocity_north, system.velocity_east, system.radius_m)
        clear = predicted_clearance(start, others, [course], lowest, self.p.turn_radius_m,
                                    self.p.predict_horizon_s, self.p.predict_step_s)
        return float(clear[0]) >= max(wanted, self.p.cpa_margin_m)

    def within(self, system: Body, course: float, j: int) -> bool:
        """`course` is reached from the formation's course by turning to side j at most to its reverse
        (or back to the other side by at most 90 deg: an edge that moved back as the cone shrank)."""
        sign = 1.0 if j == 2 else -1.0
        return wrap_pi(sign * (course - system.course)) >= -math.pi / 2

    def trials(self, system: Body, start: float, j: int, step: float = math.radians(2.0)) -> list[float]:
        """Courses from `start` towards side j in steps of `step`, up to the reverse of the formation's course."""
        sign = 1.0 if j == 2 else -1.0
        turned = wrap_pi(sign * (start - system.course))
        n = max(0, int((math.pi - turned) / step))
        return wrap_pi_array(start + sign * step * np.arange(1.0, n + 1.0)).tolist()  # the bits of wrap_pi

    def sweep(self, system: Body, obstacles: dict[str, Body], members: list[str], start: float, j: int,
               alpha: float) -> float | None:
        """Turn from `start` towards side j in 2 deg steps (up to the reverse of the formation's course)
        until the course leads into no member's cone of safety angle `alpha` (then bisect to 0.01 deg);
        None if no course does."""
        speed = self.speed(system)
        lines = [sightline(system, obstacles[n], alpha) for n in members]

        def leads_in(course: float) -> bool:
            vn, ve = speed * math.cos(course), speed * math.sin(course)
            return any(line.leads_in(vn, ve) for line in lines)

        sign = 1.0 if j == 2 else -1.0
        step = math.radians(2.0)
        trials = self.trials(system, start, j)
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

    def turn_back_clear(self, system: Body, obstacles: dict[str, Body], members: list[str], desired: float,
                         held: float, intervals: list[MergedCone], critical: bool) -> bool:
        """(5.13)-(5.15) for any number of cones: no course on the short way from `held` back to
        `desired`, `desired` included, lies in a cone widened by the exit margin (a merged cone's interval
        where it is one of courses that lead in, `compensated`) nor leads into one (for obstacles faster
        than the formation, the only test)."""
        sweep = wrap_pi(desired - held)
        n = max(1, int(abs(sweep) / math.radians(1.0)))
        speed, margin = self.speed(system), -self.p.exit_margin_rad
        lines = self.sightlines(system, obstacles, members, critical)
        intervals = [m for m in intervals if self.compensated(system, obstacles, members, m)]
        for i in range(1, n + 1):
            c = wrap_pi(held + sweep * i / n)
            if inside(c, intervals, margin) is not None:
                return False
            vn, ve = speed * math.cos(c), speed * math.sin(c)
            if any(line.leads_in(vn, ve, margin) for line in lines):
                return False
        return True
