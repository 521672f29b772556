"""COLREGs scores of one encounter, after Woerner (2016, 2019), the evaluator that NTNU's
colav-simulator and autoverification tools also use: the own ship's trajectory and the target's are
scored for safety, for rule 8 (action taken in ample time and large enough to be readily apparent)
and for the rule of the encounter: 13 (overtaking), 14 (head-on), 15/16 (crossing, give-way keeps
clear), 17 (stand-on keeps course and speed until it may act).

References:
- K. Woerner, "Multi-contact protocol-constrained collision avoidance for autonomous marine vehicles",
  PhD thesis, MIT, 2016 (ch. 5: the safety score, the delay and non-apparent-manoeuvre penalties and
  the per-rule scores, its Algorithms 4-17).
- K. Woerner, M. R. Benjamin, M. Novitzky, J. J. Leonard, "Quantifying protocol evaluation for
  autonomous collision avoidance", Autonomous Robots 43 (2019) 967-991 (the same scores, with the
  range thresholds r_min, r_nm, r_col and the penalty weights gamma).
- P. K. E. Minne, "Automatic testing of maritime collision avoidance algorithms", MSc thesis, NTNU,
  2017 (the quadratic form of the non-apparent course-change penalty used here).

This project's choices, each a deviation a reader should know:
- the own ship is the formation: its position is the barycenter (6.24), its course and speed the
  barycenter's velocity; the range that scores safety is the *clearance* of the target to the
  formation body (hulls and sweep, algorithms.formation_body), so a target through the sweep scores
  as a collision, while detection, action and delay use barycenter-to-target distance;
- the role is classified from the geometry at detection (Woerner's entry criteria with the thesis'
  sectors), independently of what the COLAV under test believed;
- a score is clipped to [0, 1]; 1 is a perfect encounter.

Angles: north-east-down, so a positive course change is a turn to starboard and a positive relative
bearing is on the starboard side.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from usvcosim.contracts.campaign import Scores
from usvcosim.services.algorithms.angles import wrap_pi, wrap_pi_array

OVERTAKING_MIN = math.radians(112.5)  # abaft the beam: 22.5 deg behind it (rule 13(b))
OVERTAKING_AHEAD = math.radians(45.0)  # the overtaking vessel is within this of the other's bow
HEAD_ON = math.radians(30.0)  # both see the other within this of their bow (rule 14)


@dataclass(frozen=True)
class Track:
    """A trajectory sampled at times t: position (north, east) [m], course over ground [rad], speed [m/s]."""

    t: np.ndarray
    north: np.ndarray
    east: np.ndarray
    course: np.ndarray
    speed: np.ndarray


@dataclass(frozen=True)
class EncounterScore:
    role: str  # the evaluator's: head-on, give-way, stand-on, overtaking, overtaken, static, none
    detect_t_s: float | None  # the target first within detect_range_m
    manoeuvre_t_s: float | None  # the own ship's first course or speed change after detection
    cpa_t_s: float | None  # least clearance after detection
    clearance_cpa_m: float | None
    relative_bearing_deg: float | None  # of the target from the own ship at detection
    course_change_deg: float | None  # largest |course change| between detection and CPA (signed)
    safety: float | None
    p_delay: float | None
    p_not_apparent: float | None
    rule8: float | None
    rule: float | None  # the score of the rule of this role (13, 14, 15, 16 or 17)
    p_not_starboard: float | None = None
    p_starboard_passing: float | None = None
    p_ahead: float | None = None
    p_stand_on: float | None = None
    p_port_turn: float | None = None

    def as_dict(self) -> dict[str, float | str | None]:
        return asdict(self)


def _clip(x: float) -> float:
    return float(min(1.0, max(0.0, x)))


def safety_score(r: float, p: Scores) -> float:
    """Woerner's range safety score S_r (2019, sec. 4.1): 1 at or beyond r_min, down by gamma_nm to r_nm,
    by gamma_col more to r_col, 0 at or below r_col (all linear)."""
    if r >= p.safe_range_m:
        return 1.0
    if r >= p.near_miss_range_m:
        return 1.0 - p.gamma_near_miss * (p.safe_range_m - r) / (p.safe_range_m - p.near_miss_range_m)
    if r > p.collision_range_m:
        return _clip(1.0 - p.gamma_near_miss
                     - p.gamma_collision * (p.near_miss_range_m - r) / (p.near_miss_range_m - p.collision_range_m))
    return 0.0


def bearings(own: Track, target: Track, i: int) -> tuple[float, float]:
    """(beta, alpha) at sample i: the target's bearing relative to the own course, and the own ship's
    relative to the target's course."""
    dn, de = target.north[i] - own.north[i], target.east[i] - own.east[i]
    beta = wrap_pi(math.atan2(de, dn) - float(own.course[i]))
    alpha = wrap_pi(math.atan2(-de, -dn) - float(target.course[i]))
    return beta, alpha


def classify(own: Track, target: Track, i: int, p: Scores) -> str:
    """The role of the own ship at sample i, by the entry criteria of Woerner (2016, Alg. 4) with the
    sectors of the thesis (5.18-5.24): overtaken / overtaking (abaft the other's beam and faster),
    head-on (each within 30 deg of the other's bow), give-way (the target on the starboard side, the own
    ship on its port side) or stand-on (the mirror image)."""
    if target.speed[i] < p.static_speed_mps:
        return "static"
    beta, alpha = bearings(own, target, i)
    uo, ut = own.speed[i], target.speed[i]
    if abs(beta) > OVERTAKING_MIN and abs(alpha) < OVERTAKING_AHEAD and ut > uo:
        return "overtaken"
    if abs(alpha) > OVERTAKING_MIN and abs(beta) < OVERTAKING_AHEAD and uo > ut:
        return "overtaking"
    if abs(beta) < HEAD_ON and abs(alpha) < HEAD_ON:
        return "head-on"
    if 0.0 < beta < OVERTAKING_MIN and -OVERTAKING_MIN < alpha < 0.0:
        return "give-way"
    if -OVERTAKING_MIN < beta < 0.0 and 0.0 < alpha < OVERTAKING_MIN:
        return "stand-on"
    return "none"


def passed_ahead(own: Track, target: Track, i0: int, i1: int, p: Scores) -> bool:
    """Did the own ship cross the target's track line ahead of the target, closer than ahead_range_m,
    between samples i0 and i1 (rules 13, 15: "avoid crossing ahead")? In the target's frame: the sign
    of the lateral offset changes while the along-track offset is positive."""
    dn = own.north[i0:i1 + 1] - target.north[i0:i1 + 1]
    de = own.east[i0:i1 + 1] - target.east[i0:i1 + 1]
    c, s = np.cos(target.course[i0:i1 + 1]), np.sin(target.course[i0:i1 + 1])
    along = dn * c + de * s
    lateral = -dn * s + de * c
    flips = np.nonzero(np.signbit(lateral[1:]) != np.signbit(lateral[:-1]))[0]
    return any(0.0 < along[j] < p.ahead_range_m or 0.0 < along[j + 1] < p.ahead_range_m for j in flips)


def score_encounter(own: Track, target: Track, clearance: np.ndarray, p: Scores,
                    role: str | None = None) -> EncounterScore:
    """Score one own-ship / target encounter; `clearance` is the target's clearance to the formation
    body at the same samples. `role` overrides the classification (a test, a known situation)."""
    rng = np.hypot(target.north - own.north, target.east - own.east)
    inside = np.nonzero(rng <= p.detect_range_m)[0]
    if len(inside) == 0:
        return EncounterScore("none", None, None, None, None, None, None, None, None, None, None, None)
    i0 = int(inside[0])
    i_cpa = i0 + int(np.argmin(clearance[i0:]))
    role = role or classify(own, target, i0, p)
    beta0, _ = bearings(own, target, i0)
    r_cpa = float(clearance[i_cpa])
    safety = safety_score(r_cpa, p)

    # What the own ship did between detection and CPA: course change (signed, + starboard) and speed.
    d_chi = wrap_pi_array(own.course[i0:i_cpa + 1] - own.course[i0])
    d_u = own.speed[i0:i_cpa + 1] - own.speed[i0]
    u0 = max(float(own.speed[i0]), 1e-6)
    k_max = int(np.argmax(np.abs(d_chi)))
    chi_max = float(d_chi[k_max])
    manoeuvring = np.nonzero((np.abs(d_chi) >= math.radians(p.course_detectable_deg))
                             | (np.abs(d_u) >= p.speed_detectable_mps))[0]
    i_man = i0 + int(manoeuvring[0]) if len(manoeuvring) else None

    # Rule 8: in ample time (the delay penalty, Woerner 2016 Alg. 12: the share of the range from
    # detection to CPA that had gone by before the manoeuvre) and readily apparent (Alg. 13-15: a
    # course change of course_apparent_deg, in Minne's quadratic form, or a speed reduction by
    # speed_apparent_ratio; either one is enough).
    r0, r_c = float(rng[i0]), float(rng[i_cpa])
    if i_man is None:
        p_delay = 1.0
    elif r0 - r_c <= 1e-9:
        p_delay = 0.0
    else:
        p_delay = _clip((r0 - float(rng[i_man])) / (r0 - r_c))
    slow = max(0.0, -float(np.min(d_u))) / u0
    p_na = (max(0.0, 1.0 - (chi_max / math.radians(p.course_apparent_deg)) ** 2)
            * max(0.0, 1.0 - (slow / p.speed_apparent_ratio) ** 2))
    rule8 = _clip(1.0 - p.gamma_delay * p_delay - p.gamma_not_apparent * p_na)
    rule16 = safety * rule8  # rule 16: the give-way vessel keeps well clear, early and substantially

    extra: dict[str, float] = {}
    if role in ("give-way", "overtaking"):  # rules 15 / 13 with 16
        ahead = 1.0 if passed_ahead(own, target, i0, len(rng) - 1, p) else 0.0
        extra["p_ahead"] = ahead
        rule = _clip(rule16 - p.gamma_ahead * ahead)
    elif role == "head-on":  # rule 14: both turn to starboard and pass port to port
        stbd = max(0.0, float(np.max(d_chi)))
        p_nsb = _clip(1.0 - stbd / math.radians(p.starboard_deg))
        beta_c, alpha_c = bearings(own, target, i_cpa)
        port_to_port = ((1.0 - math.sin(beta_c)) / 2.0) ** 2 * ((1.0 - math.sin(alpha_c)) / 2.0) ** 2
        p_sts = 1.0 - port_to_port
        extra.update(p_not_starboard=p_nsb, p_starboard_passing=p_sts)
        rule = safety * _clip(1.0 - p.gamma_delay * p_delay - p.gamma_not_apparent * p_na
                              - p.gamma_not_starboard * p_nsb - p.gamma_starboard_passing * p_sts)
    elif role in ("stand-on", "overtaken"):  # rule 17: keep course and speed until it may act
        may_act = np.nonzero(rng[i0:] <= p.act_range_m)[0]
        i_act = i0 + int(may_act[0]) if len(may_act) else len(rng) - 1
        early_chi = float(np.max(np.abs(wrap_pi_array(own.course[i0:i_act + 1] - own.course[i0]))))
        early_u = float(np.max(np.abs(own.speed[i0:i_act + 1] - own.speed[i0])))
        md, app = math.radians(p.course_detectable_deg), math.radians(p.course_apparent_deg)
        p_chi = _clip((early_chi - md) / (app - md))
        p_u = _clip((early_u - p.speed_detectable_mps) / max(p.speed_apparent_ratio * u0 - p.speed_detectable_mps,
                                                            1e-6))
        p_so = max(p_chi, p_u)
        port = 0.0
        if role == "stand-on":  # 17(c): not to port for a vessel on the own port side
            after = wrap_pi_array(own.course[i_act:i_cpa + 1] - own.course[i0]) if i_act <= i_cpa else np.zeros(1)
            port = 1.0 if float(np.min(after)) <= -md else 0.0
        extra.update(p_stand_on=p_so, p_port_turn=port)
        rule = safety * _clip(1.0 - p.gamma_stand_on * p_so - p.gamma_port_turn * port)
    elif role == "static":
        rule = rule16
    else:  # no rule applies: safety only
        rule = safety
    return EncounterScore(role, float(own.t[i0]), float(own.t[i_man]) if i_man is not None else None,
                          float(own.t[i_cpa]), r_cpa, math.degrees(beta0), math.degrees(chi_max), safety,
                          p_delay, p_na, rule8, rule, **extra)
