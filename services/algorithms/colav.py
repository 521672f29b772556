"""COLAV mode logic over time (thesis 5.2-5.7): entering and leaving collision-avoidance mode,
COLREGs role and turning direction, critical mode, CPA-time hysteresis, several obstacles.
Pure numerics; the colav service core wraps it for the bus.

Several obstacles (5.6): every obstacle within d_ca gets a cone; overlapping cones, and cones whose
gap is narrower than the formation, are merged. When the dynamic obstacles of the merged cone the
desired course points into disagree on their COLREGs role, one role is applied to all of them: the
first of ROLE_PRIORITY (head-on, give-way, overtaking, static, stand-on, overtaken) - any obligation
to turn starboard outranks the right to stand on; static obstacles in a cone with dynamic ones
defer to the dynamic role. Critical mode overrides every role.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from usvcosim.services.algorithms.angles import wrap_pi
from usvcosim.services.algorithms.caa import (
    ROLE_PRIORITY,
    Body,
    Cone,
    MergedCone,
    classify,
    cpa,
    merge_cones,
    min_distance_safety_angle,
    nearest_edge,
    turning_edge,
    vision_cone,
)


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


@dataclass
class Decision:
    ca_mode: bool = False
    critical_mode: bool = False
    avoidance_course: float | None = None  # None: keep to the route (or, in ca_mode, keep on)
    obstacle: str | None = None
    colregs: str | None = None
    turn: str = "none"
    safety_angle: float | None = None
    distance_m: float | None = None
    t_cpa_s: float | None = None


@dataclass
class Encounter:
    obstacle: str
    colregs: str
    turn: str
    critical_mode: bool
    t_in: float
    t_out: float | None = None


@dataclass
class _Active:
    members: list[str]
    role: str
    j: int | None
    hold_course: float | None
    hold_until: float
    critical: bool
    encounter: Encounter
    primary: str


@dataclass
class Colav:
    p: ColavParameters
    active: _Active | None = None
    log: list[Encounter] = field(default_factory=list)

    def _alpha(self, system: Body, obstacle: Body, critical: bool) -> float:
        if critical:
            return self.p.alpha_critical_rad
        if self.p.min_distance_m > 0.0:
            return min_distance_safety_angle(self.p.min_distance_m, system, obstacle, self.p.min_distance_method)
        return self.p.alpha_o_rad

    def _cones(self, system: Body, obstacles: dict[str, Body], names: list[str], critical: bool
               ) -> dict[str, Cone]:
        speed = max(system.speed, 0.5)
        return {n: vision_cone(system, obstacles[n], self._alpha(system, obstacles[n], critical), speed)
                for n in names}

    def step(self, t: float, system: Body, desired_course: float, obstacles: dict[str, Body]) -> Decision:
        near = [n for n, o in obstacles.items()
                if math.hypot(o.north_m - system.north_m, o.east_m - system.east_m) <= self.p.d_ca_m]
        if self.active is None:
            return self._maybe_enter(t, system, desired_course, obstacles, near)
        return self._continue(t, system, desired_course, obstacles, near)

    # --- entering (5.12) ---------------------------------------------------------------------------
    def _threat(self, system: Body, course: float, obstacles: dict[str, Body], names: list[str],
                critical: bool) -> tuple[MergedCone, dict[str, Cone]] | None:
        if not names:
            return None
        cones = self._cones(system, obstacles, names, critical)
        merged = merge_cones([cones[n] for n in names], course, system.radius_m)
        for m in merged:
            if Cone(m.port, m.starboard, 0.0, 0.0, 0.0).contains(course):
                return m, {names[i]: cones[names[i]] for i in m.members}
        return None

    def _maybe_enter(self, t: float, system: Body, course: float, obstacles: dict[str, Body],
                     near: list[str]) -> Decision:
        threat = self._threat(system, course, obstacles, near, critical=False)
        if threat is None:
            return Decision()
        merged, cones = threat
        members = list(cones)
        roles = {n: classify(system, obstacles[n], self.p.static_speed_mps) for n in members}
        dynamic = [r for r in roles.values() if r != "static"]
        role = min(dynamic or ["static"], key=ROLE_PRIORITY.index)
        primary = min(members, key=lambda n: cones[n].distance_m)
        edges = Cone(merged.port, merged.starboard, 0.0, 0.0, 0.0)
        j = turning_edge(role, edges, system.course, self.p.tie_band_rad, self.p.epsilon_overtake_rad)
        t_cpa = max(cpa(system, obstacles[n])[0] for n in members)  # (5.29): hysteresis time
        enc = Encounter(primary, role, {1: "port", 2: "starboard", None: "none"}[j], False, round(t, 6))
        self.log.append(enc)
        self.active = _Active(members, role, j, system.course if role == "stand-on" else None, t + t_cpa,
                              False, enc, primary)
        return self._continue(t, system, course, obstacles, near)

    # --- while avoiding ----------------------------------------------------------------------------
    def _continue(self, t: float, system: Body, course: float, obstacles: dict[str, Body],
                  near: list[str]) -> Decision:
        a = self.active
        assert a is not None
        members = [n for n in dict.fromkeys(a.members + near) if n in obstacles]
        # critical mode (5.26): the course the scheme commands is (strictly) inside the cone and the
        # obstacle is closer than d_critical - stand-on or overtaken while the other does not give way,
        # or an obstacle found late. Following an edge puts the commanded course on the cone's border.
        if not a.critical:
            d_min = min(math.hypot(obstacles[n].north_m - system.north_m, obstacles[n].east_m - system.east_m)
                        for n in members)
            if d_min <= self.p.d_critical_m:
                cones_now = self._cones(system, obstacles, members, critical=False)
                merged_now = merge_cones(list(cones_now.values()), course, system.radius_m)
                names_now = list(cones_now)
                m = next((m for m in merged_now if names_now.index(a.primary) in m.members), merged_now[0])
                commanded = (Cone(m.port, m.starboard, 0.0, 0.0, 0.0).edge(a.j) if a.j is not None
                             else (a.hold_course if a.hold_course is not None else course))
                margin = math.radians(0.5)
                if wrap_pi(commanded - m.port) > margin and wrap_pi(commanded - m.starboard) < -margin:
                    self._enter_critical(t, system, obstacles, members)
        cones = self._cones(system, obstacles, members, a.critical)
        merged = merge_cones(list(cones.values()), course, system.radius_m)
        names = list(cones)
        mine = next((m for m in merged if names.index(a.primary) in m.members), merged[0])
        edges = Cone(mine.port, mine.starboard, 0.0, 0.0, 0.0)
        primary = cones[a.primary]
        # leaving (5.13)-(5.15) once the CPA hysteresis (5.7) has run out
        if a.j is not None:
            clear = edges.outside_on_side(course, a.j)
        else:
            clear = not edges.contains(course)
        far = primary.distance_m > self.p.d_ca_m
        if t >= a.hold_until and (clear or far):
            a.encounter.t_out = round(t, 6)
            self.active = None
            return Decision()
        avoidance = edges.edge(a.j) if a.j is not None else a.hold_course
        t_cpa, _ = cpa(system, obstacles[a.primary])
        return Decision(True, a.critical, avoidance, a.primary, a.role, a.encounter.turn, primary.safety_angle,
                        primary.distance_m, t_cpa)

    def _enter_critical(self, t: float, system: Body, obstacles: dict[str, Body], members: list[str]) -> None:
        a = self.active
        assert a is not None
        a.critical = True
        a.encounter.critical_mode = True
        cones = self._cones(system, obstacles, members, critical=True)
        merged = merge_cones(list(cones.values()), system.course, system.radius_m)
        m = next((m for m in merged if Cone(m.port, m.starboard, 0.0, 0.0, 0.0).contains(system.course)), merged[0])
        a.j = nearest_edge(Cone(m.port, m.starboard, 0.0, 0.0, 0.0), system.course, self.p.tie_band_rad)
        a.hold_course = None
        a.encounter.turn = "starboard" if a.j == 2 else "port"
        t_cpa = max(cpa(system, obstacles[n])[0] for n in members)
        a.hold_until = max(a.hold_until, t + t_cpa + self.p.critical_extra_hysteresis_s)

    def finish(self, t: float) -> None:
        if self.active is not None and self.active.encounter.t_out is None:
            self.active.encounter.t_out = round(t, 6)


def course_to(system: Body, point: tuple[float, float]) -> float:
    return math.atan2(point[1] - system.east_m, point[0] - system.north_m)

