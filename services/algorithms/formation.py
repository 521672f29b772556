"""Formation guidance: barycenter LOS path following + formation keeping through NSB, turned into
surge and heading references for each vessel's autopilot (thesis 6.1.2-6.3). Pure numerics.

One step: barycenter and path errors (6.23-6.24) -> LOS course (6.33-6.34) and barycenter velocity
(6.32) -> NSB composition (6.9) -> per-vessel course and speed (6.10) -> surge reduced ahead of
large turns and crab-angle compensated heading (6.11) -> path parameter update (6.29-6.30).
Plain floats, like algorithms.nsb.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

from usvcosim.contracts.base import SegmentKind
from usvcosim.services.algorithms.angles import wrap_pi
from usvcosim.services.algorithms.nsb import NullSpaceController
from usvcosim.services.algorithms.path import Line, PathGenerator


class Kinematics(NamedTuple):
    """What guidance needs of one vessel: NED position, heading, body velocities (a tuple: every
    controller and COLAV makes one per vessel every step, 0.4 µs against a frozen dataclass's 1.0)."""

    north_m: float
    east_m: float
    heading_rad: float
    surge_mps: float
    sway_mps: float

    def velocity_ned(self) -> tuple[float, float]:
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        return self.surge_mps * c - self.sway_mps * s, self.surge_mps * s + self.sway_mps * c  # (3.8)

    def course(self) -> float:
        vn, ve = self.velocity_ned()
        return math.atan2(ve, vn) if math.hypot(vn, ve) > 0.1 else self.heading_rad


@dataclass
class Reference:
    surge_mps: float
    heading_rad: float
    course_rad: float  # chi_i,NSB
    speed_mps: float  # U_i,NSB


@dataclass
class FormationTelemetry:
    theta: float
    path_north_m: float
    path_east_m: float
    path_angle_rad: float
    segment: SegmentKind
    barycenter_north_m: float
    barycenter_east_m: float
    along_track_error_m: float
    cross_track_error_m: float
    los_course_rad: float
    formation_along_m: float  # (p_last - p_first) in the path frame: along-track separation
    formation_cross_m: float  # ... cross-track separation (2 d_f wanted for two vessels)
    inter_vessel_distance_m: float  # smallest pairwise distance
    collision_task_active: bool
    waypoints_reached: int
    next_waypoint: int
    route_finished: bool
    avoiding: bool


def barycenter(vessels: Sequence[Kinematics]) -> tuple[float, float]:
    """p_b (6.24), summed left to right (not sum(), whose float algorithm changed in Python 3.12)."""
    n_sum = e_sum = 0.0
    for v in vessels:
        n_sum += v.north_m
        e_sum += v.east_m
    return n_sum / len(vessels), e_sum / len(vessels)


def default_offsets(n: int, cross_track_offset_m: float) -> list[tuple[float, float]]:
    """Vessels side by side across the path, in scenario order from port (-) to starboard (+), evenly
    spaced; for two vessels (6.17a): (0, -d_f) and (0, +d_f)."""
    if n == 1:
        return [(0.0, 0.0)]
    d = cross_track_offset_m
    step = 2.0 * d / (n - 1)
    return [(0.0, d if i == n - 1 else -d + i * step) for i in range(n)]


class FormationGuidance:
    def __init__(self, waypoints: Sequence[Sequence[float]], speed_mps: float, offsets: Sequence[Sequence[float]],
                 gains_path_frame: tuple[float, float], inter_vessel_min_m: float, inter_vessel_gain: float,
                 lookahead_mu: float, k_theta: float, inscribed_radius_m: float, circle_frequency: float,
                 step_s: float, rotation_feedforward: bool = True):
        self.path = PathGenerator([(w[0], w[1]) for w in waypoints], inscribed_radius_m, circle_frequency)
        self.nsb = NullSpaceController(offsets, gains_path_frame, inter_vessel_min_m, inter_vessel_gain)
        self.speed = speed_mps  # U_d (6.32): the mission's, or COLAV's while it commands one
        self.mission_speed = speed_mps
        self.mu = lookahead_mu
        self.k_theta = k_theta
        self.h = step_s
        self.rotation_feedforward = rotation_feedforward
        self._last_theta_dot = 0.0
        self.avoiding = False
        self._episode: tuple = ()
        self.last_telemetry: FormationTelemetry | None = None

    def apply_colav(self, ca_mode: bool, course: float | None, mode: str, vessels: Sequence[Kinematics],
                    episode: tuple = (), speed: float | None = None) -> None:
        """Path update from COLAV (6.3.2): a replacement segment at `course` while in CA mode, entered and
        left through inscribed circles with suggestion 2, then the route again; the along-track speed U_d
        (6.32) is COLAV's `speed` while it commands one, the mission's otherwise.

        During a turn the circle's target angle follows `course` (6.60, "updated while turning"); on
        the straight segment a `course` that differs from it starts a new turn (COLAV changes the held
        course only when it leads into the cone again). A new `episode` (another obstacle, turning
        direction or critical mode) starts a new turn too."""
        self.speed = self.mission_speed if speed is None else speed
        bary = barycenter(vessels)
        if ca_mode and course is not None:
            segment = self.path.segment
            if not self.avoiding or episode != self._episode or (
                    isinstance(segment, Line) and abs(wrap_pi(segment.angle - course)) >= self.path.epsilon):
                self.path.avoid(course, mode, bary)
                self.avoiding = True
                self._episode = episode
                return
            self.path.avoidance_angle = course  # an arc still turning reads it
        elif self.avoiding and not ca_mode:
            self.path.resume(mode, bary)
            self.avoiding = False
            self._episode = ()

    def step(self, t_s: float, vessels: Sequence[Kinematics]) -> tuple[list[Reference], FormationTelemetry]:
        n = len(vessels)
        p = [c for v in vessels for c in (v.north_m, v.east_m)]
        pb_n, pb_e = barycenter(vessels)
        sample = self.path.sample()
        gamma = sample.angle
        cg, sg = math.cos(gamma), math.sin(gamma)
        dn, de = pb_n - sample.point[0], pb_e - sample.point[1]
        x_pb, y_pb = cg * dn + sg * de, -sg * dn + cg * de  # (6.23): R(gamma)^T (p_b - p_p)
        delta = math.sqrt(self.mu + x_pb * x_pb + y_pb * y_pb)  # (6.34)
        chi_bd = gamma - math.atan(y_pb / delta)  # (6.33)
        v_bd = (self.speed * math.cos(chi_bd), self.speed * math.sin(chi_bd))  # (6.32)
        # gamma_dot = kappa * (path speed): for the optional formation-rotation feed-forward
        turn_rate = sample.curvature * self._last_theta_dot if self.rotation_feedforward else 0.0
        out = self.nsb.step(p, gamma, v_bd, turn_rate)
        refs = []
        along = 0.0
        for i, v in enumerate(vessels):
            vn, ve = out.velocity[2 * i], out.velocity[2 * i + 1]
            U = math.hypot(vn, ve)  # (6.10a)
            chi = math.atan2(ve, vn)  # (6.10b)
            course = v.course()
            u_d = U * (1.0 + math.cos(wrap_pi(chi - course))) / 2.0  # (6.11a)
            # (6.11b), the crab angle "when u = u_d", with u_d kept >= u / 2: beyond a 90 deg course
            # error (6.11a) u_d -> 0 and the crab angle over it went to 90 deg, its gain from sway 1 / u_d
            # unbounded: a formation started facing away from its route never turned round
            psi_d = chi - math.atan2(v.sway_mps, max(u_d, 0.5 * v.surge_mps, 0.1))
            refs.append(Reference(u_d, wrap_pi(psi_d), chi, U))
            along += math.hypot(*v.velocity_ned()) * math.cos(course - gamma)
        # path parameter update (6.29)-(6.30), then segment switching
        theta_dot = along / n + self.k_theta * x_pb / math.sqrt(1.0 + x_pb * x_pb)
        self._last_theta_dot = theta_dot
        sn, se = p[-2] - p[0], p[-1] - p[1]
        pairs = [math.hypot(p[2 * i] - p[2 * j], p[2 * i + 1] - p[2 * j + 1])
                 for i in range(n) for j in range(i + 1, n)]
        tel = FormationTelemetry(
            theta=self.path.theta, path_north_m=sample.point[0], path_east_m=sample.point[1], path_angle_rad=gamma,
            segment=sample.kind, barycenter_north_m=pb_n, barycenter_east_m=pb_e,
            along_track_error_m=x_pb, cross_track_error_m=y_pb, los_course_rad=wrap_pi(chi_bd),
            formation_along_m=cg * sn + sg * se, formation_cross_m=-sg * sn + cg * se,
            inter_vessel_distance_m=min(pairs), collision_task_active=out.collision_active,
            waypoints_reached=len(self.path.reached) - 1, next_waypoint=self.path.next_waypoint,
            route_finished=self.path.finished, avoiding=self.avoiding)
        self.path.advance(theta_dot, self.h, t_s, (pb_n, pb_e))
        self.last_telemetry = tel
        return refs, tel
