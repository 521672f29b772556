"""Obstacle kinematics (3.20): a point with course and speed, timed manoeuvres reached with bounded
turn rate (3.21) and acceleration (3.22) (Assumption 3.4)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from usvcosim.contracts.scenario import Obstacle
from usvcosim.services.algorithms.angles import wrap_pi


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
