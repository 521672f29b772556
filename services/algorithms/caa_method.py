"""The thesis's method as a COLAV method (`colav.method = "caa"`, the default): constant avoidance angle with
COLREGS (ch. 5; the mode machine algorithms.colav, the cones and the way out algorithms.colav_geometry).
Its parameters are the scenario's `[colav]` section itself; it commands a course, and a speed only
where rule 8(e) slackens it (`slow_down_mps`)."""

from __future__ import annotations

import math

from pydantic import BaseModel

from usvcosim.contracts.colav import Colav as ColavSection
from usvcosim.contracts.scenario import Mission, Scenario
from usvcosim.services.algorithms.caa import Body, cpa, encounter_role
from usvcosim.services.algorithms.colav import Colav
from usvcosim.services.algorithms.colav_geometry import ColavParameters, Sight
from usvcosim.services.algorithms.colav_method import ColavDecision, ColavInput, ColavMethod, Encounter
from usvcosim.services.algorithms.prediction import best_passing_m

#: The sides a turn for a vessel of each role may go to (rules 14, 15: starboard; 13, 16 for an overtaken or a
#: static obstacle: either); the formation keeps its course for one it stands on or is overtaken by.
SIDES = {"head-on": (2,), "give-way": (2,), "overtaking": (1, 2), "static": (1, 2)}
SAMPLE_S = 0.5  # the predicted motion's sampling (prediction.best_passing_m)


class ConstantAvoidanceAngle(ColavMethod):
    name = "caa"
    Parameters = ColavSection

    def __init__(self, parameters: BaseModel, scenario: Scenario):
        super().__init__(parameters, scenario)
        if not isinstance(parameters, ColavSection):
            raise TypeError("the constant avoidance angle takes the [colav] section")
        speed = scenario.mission.speed_mps if scenario.mission is not None else 0.0
        self.logic = Colav(ColavParameters.of(parameters, speed, scenario.trajectory.inscribed_radius_m))

    @classmethod
    def problems(cls, parameters: BaseModel, scenario: Scenario) -> list[str]:
        """A wanted passing distance delta (`min_distance_m`, 5.28) the formation cannot keep from an obstacle
        of this scenario: `unkept_delta`."""
        if not isinstance(parameters, ColavSection) or parameters.min_distance_m <= 0.0 or scenario.mission is None:
            return []
        return [p for i in range(len(scenario.obstacles)) if (p := unkept_delta(scenario, parameters, i))]

    def decide(self, view: ColavInput) -> ColavDecision:
        r = view.route
        d = self.logic.step(view.t_s, view.system, r.desired_course_rad, view.tracks, r.turning, r.following_rad,
                            r.leg_course_rad)
        return ColavDecision(ca_mode=d.ca_mode, critical_mode=d.critical_mode, course_rad=d.avoidance_course,
                             obstacle=d.obstacle, colregs=d.colregs, turn=d.turn, safety_angle_rad=d.safety_angle,
                             distance_m=d.distance_m, t_cpa_s=d.t_cpa_s, speed_mps=d.speed)

    def encounters(self) -> list[Encounter]:
        return self.logic.log


def _on_route(mission: Mission, start: tuple[float, float], s: float) -> tuple[float, float, float]:
    """(north, east, course) at arc length s along the route's legs from `start` projected on the first
    (the inscribed circles left out)."""
    (n0, e0), (n1, e1) = mission.waypoints[0], mission.waypoints[1]
    c = math.atan2(e1 - e0, n1 - n0)
    s += (start[0] - n0) * math.cos(c) + (start[1] - e0) * math.sin(c)
    legs = list(zip(mission.waypoints, mission.waypoints[1:], strict=False))
    for k, ((a_n, a_e), (b_n, b_e)) in enumerate(legs):
        length = math.hypot(b_n - a_n, b_e - a_e)
        if s <= length or k == len(legs) - 1:
            c = math.atan2(b_e - a_e, b_n - a_n)
            return a_n + s * math.cos(c), a_e + s * math.sin(c), c
        s -= length
    raise AssertionError("unreachable: the last leg takes the rest")


def unkept_delta(scenario: Scenario, c: ColavSection, index: int) -> str | None:
    """Whether obstacle `index` can be passed at delta (`min_distance_m`) from its edge, centre distance
    delta + R_o: the formation sailing its route at U_d (the barycenter of the vessels' starts, the legs
    without their circles), the obstacle its course and speed (one with manoeuvres is not judged), at the
    first moment it comes within reach (d_ca, its CPA within t_ca_s, or early for a vessel it gives way to:
    colav_geometry.Sight.early) on a course that passes closer than that, the largest least distance a turn
    on R_c to the side of its COLREGs role can keep (prediction.best_passing_m). None when it can; else the
    refusal, naming the largest delta it can keep. Against a vessel it stands on, or is overtaken by, the
    formation keeps its course: not judged."""
    o = scenario.obstacles[index]
    m = scenario.mission
    if m is None or o.manoeuvres:
        return None
    u, r_c = m.speed_mps, scenario.trajectory.inscribed_radius_m
    start = (sum(v.north_m for v in scenario.vessels) / len(scenario.vessels),
             sum(v.east_m for v in scenario.vessels) / len(scenario.vessels))
    chi_o = math.radians(o.course_deg)
    vn, ve = o.speed_mps * math.cos(chi_o), o.speed_mps * math.sin(chi_o)
    wanted = c.min_distance_m + o.radius_m
    end, h = scenario.simulation.end_s, scenario.simulation.step_s
    sight = Sight(ColavParameters.of(c, u, r_c))
    for k in range(scenario.simulation.steps + 1):
        t = k * h
        n, e, course = _on_route(m, start, u * t)
        system = Body(n, e, u * math.cos(course), u * math.sin(course), 0.0)
        obstacle = Body(o.north_m + vn * t, o.east_m + ve * t, vn, ve, 0.0)
        t_cpa, d_cpa = cpa(system, obstacle)
        d = math.hypot(obstacle.north_m - n, obstacle.east_m - e)
        if d_cpa >= wanted or (d > c.d_ca_m and not 0.0 < t_cpa <= c.t_ca_s and not sight.early(system, obstacle)):
            continue
        role = encounter_role(system, obstacle, c.static_speed_mps, u)
        sides = SIDES.get(role)
        if sides is None:
            return None
        best = best_passing_m(system, obstacle, sides, u, r_c, max(end - t, SAMPLE_S), SAMPLE_S)
        if best >= wanted:
            return None
        side = "to starboard" if sides == (2,) else "to either side"
        largest = math.floor(best - o.radius_m)
        met, remedy = (f"colav.d_ca_m = {c.d_ca_m:g}", "colav.d_ca_m") if d <= c.d_ca_m else (
            f"its CPA {t_cpa:.0f} s ahead", "colav.d_ca_m or colav.t_ca_s")
        return (f"colav.min_distance_m: {c.min_distance_m:g} m cannot be kept from obstacles[{index}] ({o.name!r}, "
                f"{role}): met {d:.0f} m off ({met}), a turn on R_c = {r_c:g} m "
                f"(trajectory.inscribed_radius_m) {side} passes it at most {best:.1f} m centre to centre, "
                + (f"delta {largest} m from its edge (radius {o.radius_m:g} m): ask at most that, or raise {remedy}"
                   if largest > 0 else f"less than its radius: raise {remedy}"))
    return None
