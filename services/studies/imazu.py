"""Imazu's 22 encounter situations (H. Imazu, "Evaluation method of collision avoidance", 1987), with
the target courses as tabulated by Sawada, Sato, Majima (2021), "Automatic ship collision avoidance
using deep reinforcement learning with LSTM in continuous action spaces", J. Marine Science and
Technology 26, 509-524 (as also implemented in TU Dresden's tud_rl Imazu environments).

Every situation has the own ship on course 000 and one to three targets, all on collision course: each
reaches the point where the own ship is at `tcpa_s`. Scaled to this formation: the own ship is the
formation's barycenter at `own_speed_mps`, the targets sail at `target_speed_mps`, except the ones it
overtakes (course 000, marked slow) at `slow_speed_mps`. As in that table, situations 5 and 8 are the
same geometry.
"""

from __future__ import annotations

import math

import numpy as np

from usvcosim.contracts.campaign import Imazu, Scores
from usvcosim.services.algorithms.colregs_scores import Track, classify
from usvcosim.services.studies.encounters import Encounter, Target, start_of

SLOW = "slow"
#: Situation -> the targets' courses [deg] relative to the own course (000); SLOW marks an overtaken one.
SITUATIONS: dict[int, tuple[tuple[float, str], ...]] = {
    1: ((180, ""),),
    2: ((-90, ""),),
    3: ((0, SLOW),),
    4: ((45, ""),),
    5: ((180, ""), (-90, "")),
    6: ((-10, ""), (-45, "")),
    7: ((0, SLOW), (-45, "")),
    8: ((180, ""), (-90, "")),
    9: ((-30, ""), (-90, "")),
    10: ((-90, ""), (15, "")),
    11: ((90, ""), (-30, "")),
    12: ((180, ""), (-45, ""), (-10, "")),
    13: ((180, ""), (10, ""), (45, "")),
    14: ((-10, ""), (-45, ""), (-90, "")),
    15: ((0, SLOW), (-45, ""), (-90, "")),
    16: ((45, ""), (90, ""), (-90, "")),
    17: ((0, SLOW), (10, ""), (-45, "")),
    18: ((-135, ""), (-15, ""), (-30, "")),
    19: ((15, ""), (-15, ""), (-135, "")),
    20: ((0, SLOW), (-15, ""), (-90, "")),
    21: ((-15, ""), (15, ""), (-90, "")),
    22: ((0, SLOW), (-45, ""), (-90, "")),
}


def role_at_start(own_speed: float, north: float, east: float, course: float, speed: float) -> str:
    """The formation's role by the evaluator's entry criteria (algorithms.colregs_scores.classify) at t = 0."""
    one = np.zeros(1)
    own = Track(one, one, one, one, np.full(1, own_speed))
    target = Track(one, np.full(1, north), np.full(1, east), np.full(1, course), np.full(1, speed))
    return classify(own, target, 0, Scores())


def situation(n: int, p: Imazu) -> Encounter:
    targets = []
    for course_deg, mark in SITUATIONS[n]:
        speed = p.slow_speed_mps if mark == SLOW else p.target_speed_mps
        course = math.radians(course_deg)
        north, east = start_of(p.own_speed_mps, course, speed, p.tcpa_s, 0.0)
        role = role_at_start(p.own_speed_mps, north, east, course, speed)
        targets.append(Target(role, -course, speed, p.tcpa_s, 0.0, p.behaviour, north, east, course_deg % 360.0,
                              math.degrees(math.atan2(east, north))))
    return Encounter(f"imazu-{n:02d}", n, p.own_speed_mps, tuple(targets), p.tcpa_s + p.after_cpa_s,
                     label=f"Imazu situation {n}")


def situations(p: Imazu) -> list[Encounter]:
    return [situation(n, p) for n in p.cases]
