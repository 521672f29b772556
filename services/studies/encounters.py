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

from usvcosim.contracts.scenario import Scenario, validate_scenario

#: Course difference own - target (5.17) per role, radians: (low, high).
ROLE_SECTORS: dict[str, tuple[float, float]] = {
    "head-on": (29 * math.pi / 30, math.pi),  # (5.18), either sign
    "give-way": (3 * math.pi / 8 + 0.05, 29 * math.pi / 30 - 0.05),  # (5.20): target crossing from starboard
    "stand-on": (-(29 * math.pi / 30 - 0.05), -(3 * math.pi / 8 + 0.05)),  # (5.22): from port
    "overtaking": (-math.pi / 8, math.pi / 8),  # (5.24), the formation faster
    "overtaken": (-math.pi / 8, math.pi / 8),  # (5.24), the target faster
}
ROLES = tuple(ROLE_SECTORS)


@dataclass(frozen=True)
class EncounterSpec:
    """What to draw (the campaign file's [encounters] table)."""

    count: int = 100
    seed: int = 0
    roles: tuple[str, ...] = ROLES
    own_speed_mps: tuple[float, float] = (4.0, 6.0)
    target_speed_mps: tuple[float, float] = (1.5, 6.0)
    targets: tuple[int, int] = (1, 3)
    give_way_share: float = 0.5
    tcpa_s: tuple[float, float] = (100.0, 200.0)
    dcpa_m: tuple[float, float] = (0.0, 20.0)
    stagger_s: float = 40.0  # later targets reach their CPA within this of the first
    after_cpa_s: float = 150.0  # simulated after the last CPA
    base: dict[str, Any] | None = None  # scenario keys every encounter gets (colav, formation, ...)

    def __post_init__(self) -> None:
        unknown = sorted(set(self.roles) - set(ROLES))
        if unknown:
            raise ValueError(f"encounters.roles: unknown role(s) {', '.join(unknown)}; roles are {', '.join(ROLES)}")
        if not 1 <= self.targets[0] <= self.targets[1] <= 5:
            raise ValueError("encounters.targets: need 1 <= min <= max <= 5")
        for name in ("own_speed_mps", "target_speed_mps", "tcpa_s", "dcpa_m"):
            lo, hi = getattr(self, name)
            if not 0.0 <= lo <= hi:
                raise ValueError(f"encounters.{name}: need 0 <= min <= max")
        if not 0.0 <= self.give_way_share <= 1.0:
            raise ValueError("encounters.give_way_share: need a share in [0, 1]")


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

    def document(self, base: dict[str, Any] | None = None) -> dict[str, Any]:
        """The scenario as a TOML-like document."""
        u = self.own_speed_mps
        route_end = u * self.duration_s + 2000.0
        doc: dict[str, Any] = {
            "name": self.name,
            "description": "random encounter: " + ", ".join(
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


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(bounds[0], bounds[1])) if bounds[1] > bounds[0] else float(bounds[0])


def draw(spec: EncounterSpec, index: int) -> Encounter:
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
        vn, ve = speed * math.cos(course), speed * math.sin(course)
        # at t_CPA the barycenter is at (u tcpa, 0); the target is dcpa across the relative velocity
        rn, re = vn - u, ve
        rel = math.hypot(rn, re)
        across = (-re / rel, rn / rel) if rel > 1e-9 else (0.0, 1.0)
        cn, ce = u * tcpa + dcpa * across[0], dcpa * across[1]
        north, east = cn - vn * tcpa, ce - ve * tcpa
        behaviour = "colregs" if rng.random() < spec.give_way_share else "keep"
        targets.append(Target(role, dchi, speed, tcpa, abs(dcpa), behaviour, north, east,
                              math.degrees(course) % 360.0, math.degrees(math.atan2(east, north))))
    duration = max(t.tcpa_s for t in targets) + spec.after_cpa_s
    return Encounter(f"encounter-{spec.seed}-{index:05d}", index, u, tuple(targets), duration)


def encounters(spec: EncounterSpec) -> Iterator[Encounter]:
    for i in range(spec.count):
        yield draw(spec, i)
