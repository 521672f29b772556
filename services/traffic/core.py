"""Traffic core: obstacles with the kinematics of (3.20), timed manoeuvres reached with bounded turn
rate and acceleration (Assumption 3.4), static obstacles (speed 0).

Step k publishes the ground truth stamped k and the tracks the vessels' sensors see stamped k:
course over ground, not heading (Assumption 5.1), with optional Gaussian noise (drawn from the
scenario seed, so runs repeat) and an optional update rate (between updates the last measurement
is repeated). Then every obstacle advances to t_k+1.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from contracts import topics
from contracts.messages import Message, ObstacleTrack, ObstacleTracks
from contracts.scenario import Obstacle, Scenario
from services.colav.caa import wrap
from services.runtime.core import Core, Need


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

    def track(self) -> ObstacleTrack:
        return ObstacleTrack(name=self.spec.name, north_m=self.north_m, east_m=self.east_m,
                             course_rad=wrap(self.course_rad), speed_mps=self.speed_mps, radius_m=self.spec.radius_m)

    def advance(self, t: float, h: float, max_turn: float, max_accel: float) -> None:
        for m in self.spec.manoeuvres:
            if abs(m.at_s - t) < 0.5 * h:  # a manoeuvre starts at the step nearest its time
                if m.course_deg is not None:
                    self.target_course = math.radians(m.course_deg)
                if m.speed_mps is not None:
                    self.target_speed = m.speed_mps
        dc = wrap(self.target_course - self.course_rad)
        r_o = max(-max_turn, min(max_turn, dc / h))  # (3.21)
        du = self.target_speed - self.speed_mps
        a_o = max(-max_accel, min(max_accel, du / h))  # (3.22)
        self.course_rad += h * r_o  # (3.20c)
        self.speed_mps = max(0.0, self.speed_mps + h * a_o)  # (3.20d)
        self.north_m += h * self.speed_mps * math.cos(self.course_rad)  # (3.20a)
        self.east_m += h * self.speed_mps * math.sin(self.course_rad)  # (3.20b)


class TrafficCore(Core):
    kind = "traffic"

    def __init__(self, scenario: Scenario, run_id: str, instance: str = "traffic"):
        super().__init__(instance, run_id, scenario.simulation.step_s)
        t = scenario.traffic
        self.obstacles = [ObstacleState.start(o) for o in scenario.obstacles]
        self.max_turn = math.radians(t.max_turn_rate_deg_s)
        self.max_accel = t.max_acceleration_mps2
        self.noise = (t.position_noise_m, math.radians(t.course_noise_deg), t.speed_noise_mps)
        self.every = max(1, int(round(1.0 / (t.update_rate_hz * self.step_s)))) if t.update_rate_hz else 1
        self.rng = np.random.default_rng([scenario.simulation.seed, 3])
        self._truth_key = topics.tracks(run_id, ground_truth=True)
        self._sensed_key = topics.tracks(run_id)
        self._last_sensed: list[ObstacleTrack] = []

    def subscriptions(self) -> list[str]:
        return []

    def publications(self) -> list[str]:
        return [self._truth_key, self._sensed_key]

    def needs(self, k: int) -> list[Need]:
        return []

    def _sense(self, truth: list[ObstacleTrack]) -> list[ObstacleTrack]:
        sp, sc, su = self.noise
        if not any(self.noise):
            return truth
        out = []
        for tr in truth:
            dn, de = self.rng.normal(0.0, sp, 2) if sp else (0.0, 0.0)
            dc = float(self.rng.normal(0.0, sc)) if sc and tr.speed_mps > 0 else 0.0
            du = float(self.rng.normal(0.0, su)) if su and tr.speed_mps > 0 else 0.0
            out.append(tr.model_copy(update={"north_m": tr.north_m + float(dn), "east_m": tr.east_m + float(de),
                                             "course_rad": wrap(tr.course_rad + dc),
                                             "speed_mps": max(0.0, tr.speed_mps + du)}))
        return out

    def step(self, k: int, inputs: Mapping[str, Message | None]) -> list[tuple[str, Message]]:
        truth = [o.track() for o in self.obstacles]
        if k % self.every == 0 or not self._last_sensed:
            self._last_sensed = self._sense(truth)
        out: list[tuple[str, Message]] = [
            (self._truth_key, ObstacleTracks(header=self.header(self._truth_key, k), ground_truth=True, tracks=truth)),
            (self._sensed_key, ObstacleTracks(header=self.header(self._sensed_key, k), ground_truth=False,
                                              tracks=self._last_sensed)),
        ]
        for o in self.obstacles:
            o.advance(k * self.step_s, self.step_s, self.max_turn, self.max_accel)
        self.counters.steps += 1
        return out
