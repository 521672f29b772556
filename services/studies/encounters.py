"""A seeded generator of random encounters: the formation on a straight route, one to three targets
put on collision course at a chosen time to the closest point of approach (TCPA) and distance at it
(DCPA, near zero), in every COLREGs role, some of them giving way by the rules, others not.

Each target is placed backwards from its CPA: the formation's barycenter sails north at U; the
target's course difference to it (5.17) is drawn from its role's sector (5.18-5.24), its speed from
the role's range (slower to be overtaken, faster to overtake), its position at t_CPA is the
barycenter's then plus the DCPA across the line of sight, and its start is that point minus t_CPA
times its velocity. Encounter i of seed s is a pure function of (s, i): the same campaign draws the
same encounters on any machine and in any order.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from usvcosim.contracts.campaign import ENCOUNTER_ROLES, Encounters
from usvcosim.contracts.scenario import Scenario
from usvcosim.contracts.scenario_file import validate_scenario
from usvcosim.services.algorithms.caa import ABAFT, HEAD_ON

#: Course difference own - target (5.17) per role, radians: (low, high), drawn inside the classifier's own
#: sectors (algorithms.caa: HEAD_ON, ABAFT), 0.05 rad clear of their borders.
ROLE_SECTORS: dict[str, tuple[float, float]] = {
    "head-on": (HEAD_ON, math.pi),  # (5.18), either sign
    "give-way": (ABAFT + 0.05, HEAD_ON - 0.05),  # (5.20): target crossing from starboard
    "stand-on": (-(HEAD_ON - 0.05), -(ABAFT + 0.05)),  # (5.22): from port
    "overtaking": (-math.pi / 8, math.pi / 8),  # (5.24), the formation faster
    "overtaken": (-math.pi / 8, math.pi / 8),  # (5.24), the target faster
}
ROLES = tuple(ROLE_SECTORS)
if ROLES != ENCOUNTER_ROLES:  # checked on import (an `assert` would vanish under python -O)
    raise RuntimeError("encounters: the campaign contract must name the generator's roles, in the same order")


@dataclass(frozen=True)
class Target:
    role: str
    course_difference_rad: float
    speed_mps: float
    tcpa_s: float
    dcpa_m: float
    behaviour: str
    north_m: float
    east_m: float
    course_deg: float
    relative_bearing_deg: float  # of the target from the barycenter at t = 0, relative to the route


@dataclass(frozen=True)
class Encounter:
    name: str
    index: int
    own_speed_mps: float
    targets: tuple[Target, ...]
    duration_s: float
    label: str = "random encounter"

    def document(self, base: dict[str, Any] | None = None) -> dict[str, Any]:
        """The scenario as a TOML-like document."""
        u = self.own_speed_mps
        route_end = u * self.duration_s + 2000.0
        doc: dict[str, Any] = {
            "name": self.name,
            "description": f"{self.label}: " + ", ".join(
                f"{t.role} ({t.behaviour}, {t.speed_mps:.1f} m/s, TCPA {t.tcpa_s:.0f} s)" for t in self.targets),
            "simulation": {"duration_s": round(self.duration_s, 1), "step_s": 0.1},
            "mission": {"waypoints": [[0.0, 0.0], [route_end, 0.0]], "speed_mps": u},
            "vessels": [{"name": "odin", "north_m": 0.0, "east_m": -20.0, "heading_deg": 0.0, "surge_mps": u},
                        {"name": "frigg", "north_m": 0.0, "east_m": 20.0, "heading_deg": 0.0, "surge_mps": u}],
            "obstacles": [{"name": f"t{i}", "north_m": round(t.north_m, 3), "east_m": round(t.east_m, 3),
                           "course_deg": round(t.course_deg, 4), "speed_mps": round(t.speed_mps, 3),
                           "radius_m": 5.0, "behaviour": t.behaviour} for i, t in enumerate(self.targets)],
        }
        for key, value in (base or {}).items():
            if isinstance(value, dict) and isinstance(doc.get(key), dict):
                doc[key] = {**doc[key], **value}
            else:
                doc[key] = value
        return doc

    def scenario(self, base: dict[str, Any] | None = None) -> Scenario:
        return validate_scenario(self.document(base), f"encounter {self.name}")


def start_of(own_speed: float, course: float, speed: float, tcpa: float, dcpa: float) -> tuple[float, float]:
    """Where a target of this course [rad] and speed starts so that, the barycenter sailing north from the
    origin at own_speed, its closest approach is dcpa (signed, across the relative velocity) at tcpa."""
    vn, ve = speed * math.cos(course), speed * math.sin(course)
    rn, re = vn - own_speed, ve
    rel = math.hypot(rn, re)
    across = (-re / rel, rn / rel) if rel > 1e-9 else (0.0, 1.0)
    cn, ce = own_speed * tcpa + dcpa * across[0], dcpa * across[1]
    return cn - vn * tcpa, ce - ve * tcpa


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(bounds[0], bounds[1])) if bounds[1] > bounds[0] else float(bounds[0])


def draw(spec: Encounters, index: int) -> Encounter:
    """Encounter `index` of `spec` (a pure function of spec.seed and index)."""
    rng = np.random.default_rng([spec.seed, index, 0x5EA])
    u = _uniform(rng, spec.own_speed_mps)
    n_targets = int(rng.integers(spec.targets[0], spec.targets[1] + 1))
    first_tcpa = _uniform(rng, spec.tcpa_s)
    targets = []
    for j in range(n_targets):
        role = str(rng.choice(list(spec.roles)))
        lo, hi = ROLE_SECTORS[role]
        dchi = _uniform(rng, (lo, hi))
        if role == "head-on" and rng.random() < 0.5:
            dchi = -dchi
        lo_u, hi_u = spec.target_speed_mps
        if role == "overtaking":  # the formation must be faster: the target at most 70 % of U
            speed = _uniform(rng, (min(lo_u, 0.3 * u), 0.7 * u))
        elif role == "overtaken":  # the target overtakes: at least 1 m/s faster
            speed = _uniform(rng, (u + 1.0, max(hi_u, u + 2.5)))
        else:
            speed = _uniform(rng, (lo_u, hi_u))
        tcpa = first_tcpa if j == 0 else first_tcpa + _uniform(rng, (-spec.stagger_s, spec.stagger_s))
        tcpa = max(tcpa, 30.0)
        dcpa = _uniform(rng, spec.dcpa_m) * (1.0 if rng.random() < 0.5 else -1.0)
        course = -dchi  # own course is 0 (north): chi_o = chi_b - dchi
        north, east = start_of(u, course, speed, tcpa, dcpa)
        behaviour = "colregs" if rng.random() < spec.give_way_share else "keep"
        targets.append(Target(role, dchi, speed, tcpa, abs(dcpa), behaviour, north, east,
                              math.degrees(course) % 360.0, math.degrees(math.atan2(east, north))))
    duration = max(t.tcpa_s for t in targets) + spec.after_cpa_s
    return Encounter(f"encounter-{spec.seed}-{index:05d}", index, u, tuple(targets), duration)


def encounters(spec: Encounters) -> Iterator[Encounter]:
    for i in range(spec.count):
        yield draw(spec, i)
