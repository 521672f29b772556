"""Obstacle kinematics (3.20): a point with course and speed, timed manoeuvres reached with bounded
turn rate (3.21) and acceleration (3.22) (Assumption 3.4); and the give-way rule a target that
follows COLREGs itself applies."""

from __future__ import annotations

import math
from dataclasses import dataclass

from usvcosim.contracts.scenario import Obstacle
from usvcosim.services.algorithms.angles import wrap_pi
from usvcosim.services.algorithms.caa import (
    Body,
    Cone,
    classify,
    cpa,
    min_distance_safety_angle,
    turning_edge,
    vision_cone,
)


@dataclass
class ObstacleState:
    spec: Obstacle
    north_m: float
    east_m: float
    course_rad: float
    speed_mps: float
    target_course: float
    target_speed: float

    @classmethod
    def start(cls, spec: Obstacle) -> ObstacleState:
        c = math.radians(spec.course_deg)
        return cls(spec, spec.north_m, spec.east_m, c, spec.speed_mps, c, spec.speed_mps)

    def advance(self, t: float, h: float, max_turn: float, max_accel: float) -> None:
        """From t to t + h: start the manoeuvres due at t, then integrate (3.20) one step."""
        for m in self.spec.manoeuvres:
            if abs(m.at_s - t) < 0.5 * h:  # a manoeuvre starts at the step nearest its time
                if m.course_deg is not None:
                    self.target_course = math.radians(m.course_deg)
                if m.speed_mps is not None:
                    self.target_speed = m.speed_mps
        dc = wrap_pi(self.target_course - self.course_rad)
        r_o = max(-max_turn, min(max_turn, dc / h))  # (3.21)
        du = self.target_speed - self.speed_mps
        a_o = max(-max_accel, min(max_accel, du / h))  # (3.22)
        self.course_rad += h * r_o  # (3.20c)
        self.speed_mps = max(0.0, self.speed_mps + h * a_o)  # (3.20d)
        self.north_m += h * self.speed_mps * math.cos(self.course_rad)  # (3.20a)
        self.east_m += h * self.speed_mps * math.sin(self.course_rad)  # (3.20b)


@dataclass
class GiveWay:
    """A target that follows the rules itself (behaviour = "colregs"): once the formation is within
    `range_m` on collision course (its CPA within the two radii plus `margin_m`), a target that must
    keep out of the way - head-on (rule 14), crossing with the formation on its starboard side
    (rules 15-16), overtaking (rule 13) - turns to the edge of its own constant-avoidance-angle cone
    to the formation (thesis ch. 5 from the target's side: starboard for head-on and crossing), and
    keeps out of the way until past and clear (rules 8(d), 13(d)): its CPA has passed and the course
    it had passes the formation clear again; then it resumes that course. While it acts it checks
    that its action works (rule 8(d)): when the course it holds would pass the formation within half
    the margin (the formation manoeuvred), it turns on to the same edge of the cone as it is now. A
    stand-on or overtaken target keeps course and speed."""

    range_m: float
    safety_angle_rad: float
    margin_m: float = 30.0
    active: bool = False
    resume_course: float = 0.0
    edge: int = 0  # the cone edge j the action turned to

    def _threatened(self, own: Body, formation: Body, margin_m: float) -> bool:
        t_cpa, d_cpa = cpa(own, formation)
        return t_cpa > 0.0 and d_cpa <= formation.radius_m + own.radius_m + margin_m

    def update(self, o: ObstacleState, formation: Body, tie_band_rad: float = math.radians(2.0)) -> None:
        own = self._sailing(o, o.course_rad)
        if self.active:
            if cpa(own, formation)[0] <= 0.0 and not self._threatened(
                    self._sailing(o, self.resume_course), formation, self.margin_m):  # past and clear
                o.target_course = self.resume_course
                self.active = False
                return
            if self._threatened(self._sailing(o, o.target_course), formation, 0.5 * self.margin_m):
                o.target_course = self._cone(own, formation).edge(self.edge)  # rule 8(d): it no longer works
            return
        if math.hypot(formation.north_m - o.north_m, formation.east_m - o.east_m) > self.range_m:
            return
        if not self._threatened(own, formation, self.margin_m):
            return
        role = classify(own, formation, static_speed_mps=0.2)
        if role not in ("head-on", "give-way", "overtaking"):
            return
        cone = self._cone(own, formation)
        j = turning_edge(role, cone, own.course, tie_band_rad, 0.0)
        if j is None:
            return
        self.active = True
        self.edge = j
        self.resume_course = o.target_course
        o.target_course = cone.edge(j)

    @staticmethod
    def _sailing(o: ObstacleState, course: float) -> Body:
        u = o.speed_mps
        return Body(o.north_m, o.east_m, u * math.cos(course), u * math.sin(course), o.spec.radius_m)

    def _cone(self, own: Body, formation: Body) -> Cone:
        """The cone with the safety angle, or the larger one whose edge passes the formation `margin_m`
        clear (5.28)-(5.31), the exact tangent: met late (close), the safety angle alone passes nearer."""
        wanted = min_distance_safety_angle(own.radius_m + self.margin_m, own, formation, "tangent")
        return vision_cone(own, formation, max(self.safety_angle_rad, wanted), max(own.speed, 0.5))
