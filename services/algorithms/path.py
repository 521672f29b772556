"""Barycenter path: waypoint lines (6.51-6.55), inscribed circles with a fixed radius (6.58-6.60)
and the replacement segments of collision avoidance (6.56, 6.57). Pure numerics.

The path is a sequence of segments, each parameterised by the path variable theta (reset to 0 at
the start of every segment, so the path is continuous, 6.57/6.59b):

* `Line`: p(theta) = origin + theta [cos gamma, sin gamma] (6.52, 6.56-6.57), |dp/dtheta| = 1.
* `Arc`: xi = gamma_entrance + s (-pi/2 + theta f_c), p = c + R_c [cos xi, sin xi] (6.59), with the
  centre c = p_entrance + R_c [cos gamma_c, sin gamma_c], gamma_c = gamma_entrance + s pi/2 (6.58).
  |dp/dtheta| = R_c f_c; the theta update divides by it so that the path point moves at the
  barycenter's along-track speed on arcs too (with f_c = 1/R_c this is exactly arc length).

Turning: the target angle gamma_new (towards the next waypoint, or the avoidance course) is
recomputed on every step of the turn (a waypoint inside the turning circle, which no tangent points at:
the leg's own direction); the arc ends when |gamma_p - gamma_new| < epsilon_c (6.60),
or when the step has turned the tangent past gamma_new (a step turns U h / R_c, more than the
window 2 epsilon_c once R_c < U h / (2 epsilon_c), 29 m at 5 m/s and h = 0.1 s), and a line from
the arc's end point towards the target begins. A waypoint line is left by the
along-track rule (6.55): when the along-track distance still to go is below R_c tan(|dgamma|/2)
(where a circle of radius R_c tangent to both legs starts), never by a circle of acceptance, so a
cross-track error cannot trap the formation on a segment.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from usvcosim.contracts.base import SegmentKind
from usvcosim.services.algorithms.angles import wrap_pi


@dataclass
class Line:
    origin: tuple[float, float]
    angle: float
    target: int | None = None  # index of the waypoint this line leads to (None: avoidance / beyond)
    kind: SegmentKind = "line"

    def point(self, theta: float) -> tuple[float, float]:
        return (self.origin[0] + theta * math.cos(self.angle), self.origin[1] + theta * math.sin(self.angle))

    def tangent_angle(self, theta: float) -> float:
        return self.angle

    def curvature(self) -> float:
        return 0.0

    def speed(self) -> float:
        """|dp/dtheta|."""
        return 1.0


@dataclass
class Arc:
    entrance: tuple[float, float]
    entrance_angle: float
    direction: float  # +1 turns starboard (clockwise seen from above in NED), -1 port
    radius: float
    frequency: float
    kind: SegmentKind = "arc"
    centre: tuple[float, float] = field(init=False)

    def __post_init__(self) -> None:
        gamma_c = self.entrance_angle + self.direction * math.pi / 2  # (6.58b)
        self.centre = (self.entrance[0] + self.radius * math.cos(gamma_c),
                       self.entrance[1] + self.radius * math.sin(gamma_c))  # (6.58a)

    def xi(self, theta: float) -> float:
        return self.entrance_angle + self.direction * (-math.pi / 2 + theta * self.frequency)  # (6.59b)

    def point(self, theta: float) -> tuple[float, float]:
        xi = self.xi(theta)
        return (self.centre[0] + self.radius * math.cos(xi), self.centre[1] + self.radius * math.sin(xi))

    def tangent_angle(self, theta: float) -> float:
        return wrap_pi(self.entrance_angle + self.direction * theta * self.frequency)

    def curvature(self) -> float:
        return self.direction / self.radius

    def speed(self) -> float:
        return self.radius * self.frequency


Segment = Line | Arc


@dataclass
class PathSample:
    point: tuple[float, float]
    angle: float  # gamma_p(theta)
    curvature: float
    kind: SegmentKind


class PathGenerator:
    """Waypoint route with inscribed circles and collision-avoidance replacement segments."""

    def __init__(self, waypoints: list[tuple[float, float]], radius: float, frequency: float,
                 switch_epsilon_rad: float = math.radians(0.5)):
        if len(waypoints) < 2:
            raise ValueError("a route needs at least two waypoints")
        self.waypoints = [(float(w[0]), float(w[1])) for w in waypoints]
        self.radius = radius
        self.frequency = frequency
        self.epsilon = switch_epsilon_rad
        self.theta = 0.0
        first = self.waypoints[0]
        self.segment: Segment = Line(first, self._bearing(first, self.waypoints[1]), target=1)
        self.next_waypoint = 1  # index of the waypoint the route is heading for
        self.reached: list[int] = [0]
        self.reached_at_s: list[float] = [0.0]
        self.finished = False
        self.avoidance_angle: float | None = None  # set while a COLAV replacement is active
        self._turn_target: int | None = None  # waypoint an arc is turning towards (None: avoidance)

    @staticmethod
    def _bearing(a: tuple[float, float], b: tuple[float, float]) -> float:
        return math.atan2(b[1] - a[1], b[0] - a[0])

    def sample(self) -> PathSample:
        s = self.segment
        return PathSample(s.point(self.theta), s.tangent_angle(self.theta), s.curvature(), s.kind)

    # --- path parameter update ---------------------------------------------------------------------
    def advance(self, theta_dot: float, h: float, t_s: float, barycenter: tuple[float, float]) -> None:
        """theta += h * theta_dot / |dp/dtheta| (6.29), then switch segments where due."""
        d_theta = h * theta_dot / self.segment.speed()
        self.theta += d_theta
        self._switch(t_s, barycenter, abs(d_theta * self.frequency))

    def _switch(self, t_s: float, barycenter: tuple[float, float], turned: float) -> None:
        """`turned`: how far an arc's tangent turned in this step (rad)."""
        if self.avoidance_angle is not None:
            self._passed_while_avoiding(t_s, barycenter)
        s = self.segment
        here = s.point(self.theta)
        if isinstance(s, Arc):
            target = self._target_angle(here)
            tangent = s.tangent_angle(self.theta)
            ahead = wrap_pi(target - tangent)
            # (6.60), or the tangent stepped past the target in this step: a step turning more than
            # the 2 epsilon_c window (U h > 2 epsilon_c R_c: a small R_c, a long step) jumped over
            # it, and the arc went on round the whole circle, again and again
            if abs(ahead) < self.epsilon or (ahead * s.direction < 0.0 and abs(ahead) <= turned + self.epsilon):
                self._start_line(here, target, self._turn_target)
            elif ahead * s.direction < 0.0 and self.avoidance_angle is not None and self._turn_target is None:
                # COLAV moved the avoidance angle back behind the turn: a circle the other way towards it
                # (kept on, the arc went round the whole circle until its tangent met the angle again)
                self._begin_turn(here, tangent, None)
            return
        if s.target is None or self.finished:
            return
        goal = self.waypoints[s.target]
        # (6.55): along-track distance still to go on this leg, from the barycenter's projection
        to_go = (goal[0] - barycenter[0]) * math.cos(s.angle) + (goal[1] - barycenter[1]) * math.sin(s.angle)
        if s.target == len(self.waypoints) - 1:
            if to_go <= 0.0:
                self._mark_reached(s.target, t_s)
                self.finished = True  # keep going straight along the last leg
            return
        if to_go <= self._switch_distance(s.target, s.angle, self._leg_length(s.origin, goal)):
            self._mark_reached(s.target, t_s)
            self.next_waypoint = s.target + 1
            self._begin_turn(here, s.angle, self.next_waypoint)

    def _switch_distance(self, i: int, angle: float, leg_length: float) -> float:
        """(6.55): the along-track distance before waypoint i (not the last) at which the turn onto the
        next leg starts, R_c tan(|dgamma|/2), arriving on a course `angle`, at most the leg's length."""
        dgamma = wrap_pi(self._bearing(self.waypoints[i], self.waypoints[i + 1]) - angle)
        return min(self.radius * math.tan(min(abs(dgamma), math.radians(150)) / 2), leg_length)

    def _passed_while_avoiding(self, t_s: float, barycenter: tuple[float, float]) -> None:
        """The along-track rule (6.55) on the route's own legs while COLAV's replacement segment is
        followed: a waypoint the avoidance carried the formation past counts as reached, and the route
        resumes towards the next one. Before, it resumed towards the waypoint behind it, and one an
        obstacle lay on was circled for ever (avoid, resume, avoid)."""
        last = len(self.waypoints) - 1
        while not self.finished:
            i = self.next_waypoint
            start, goal = self.waypoints[i - 1], self.waypoints[i]
            angle = self._bearing(start, goal)
            to_go = (goal[0] - barycenter[0]) * math.cos(angle) + (goal[1] - barycenter[1]) * math.sin(angle)
            if to_go > (0.0 if i == last else
                        self._switch_distance(i, angle, math.hypot(goal[0] - start[0], goal[1] - start[1]))):
                return
            self._mark_reached(i, t_s)
            if i == last:
                self.finished = True  # resumed: straight on along the last leg
            else:
                self.next_waypoint = i + 1

    @staticmethod
    def _leg_length(origin: tuple[float, float], goal: tuple[float, float]) -> float:
        return math.hypot(goal[0] - origin[0], goal[1] - origin[1])

    def _last_leg_angle(self) -> float:
        return self._bearing(self.waypoints[-2], self.waypoints[-1])

    def _mark_reached(self, index: int, t_s: float) -> None:
        if index not in self.reached:
            self.reached.append(index)
            self.reached_at_s.append(t_s)

    def _target_angle(self, here: tuple[float, float]) -> float:
        if self._turn_target is None:  # avoiding, or back from it after the route's last waypoint
            return self.avoidance_angle if self.avoidance_angle is not None else self._last_leg_angle()
        goal = self.waypoints[self._turn_target]
        s = self.segment
        if isinstance(s, Arc) and math.hypot(goal[0] - s.centre[0], goal[1] - s.centre[1]) < s.radius:
            # the waypoint lies inside the turning circle: the bearing to it from a point of the circle
            # always points inwards, the tangent never meets it, and the arc went round for ever (a
            # lawnmower route whose lanes are closer than 2 R_c). Turn onto the leg's own direction
            # instead: the line then leads past the waypoint, whose along-track rule (6.55) still holds
            return self._bearing(self.waypoints[self._turn_target - 1], goal)
        return self._bearing(here, goal)

    def _begin_turn(self, here: tuple[float, float], angle: float, target: int | None) -> None:
        self._turn_target = target
        new = self._target_angle(here)
        d = wrap_pi(new - angle)
        if abs(d) < self.epsilon:
            self._start_line(here, new, target)
            return
        self.segment = Arc(here, angle, 1.0 if d > 0 else -1.0, self.radius, self.frequency)
        self.theta = 0.0

    def _start_line(self, here: tuple[float, float], angle: float, target: int | None) -> None:
        self.segment = Line(here, angle, target=target)
        self.theta = 0.0

    # --- hooks for collision avoidance (thesis 6.3.2) ----------------------------------------------
    def avoid(self, angle: float, mode: str, barycenter: tuple[float, float]) -> None:
        """Replace the path by a straight segment with course `angle`.

        mode "continue" (suggestion 2, 6.57): from the current path point, entered through an
        inscribed circle; "restart" (suggestion 1, 6.56): a line starting at the barycenter."""
        self.avoidance_angle = angle
        if mode == "restart":
            self._turn_target = None
            self._start_line(barycenter, angle, None)
            return
        here = self.segment.point(self.theta)
        self._begin_turn(here, self.segment.tangent_angle(self.theta), None)

    def resume(self, mode: str, barycenter: tuple[float, float]) -> None:
        """Back to the route: towards the next waypoint through an inscribed circle (suggestion 2),
        or, for suggestion 1, back onto the original leg."""
        self.avoidance_angle = None
        if mode == "restart":
            target = self.next_waypoint
            origin = self.waypoints[target - 1]
            angle = self._bearing(origin, self.waypoints[target])
            # keep the along-track progress: project the barycenter onto the original leg
            along = (barycenter[0] - origin[0]) * math.cos(angle) + (barycenter[1] - origin[1]) * math.sin(angle)
            self.segment = Line(origin, angle, target=target)
            self.theta = max(along, 0.0)
            self._turn_target = None
            return
        here = self.segment.point(self.theta)
        self._begin_turn(here, self.segment.tangent_angle(self.theta), None if self.finished else self.next_waypoint)
