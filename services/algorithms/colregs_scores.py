"""COLREGs scores of one encounter, as the open NTNU evaluator computes them (the class AutoVerification,
which implements Woerner's algorithms with Minne's variants; NTNU's colav-simulator scores with its
successor): safety from range and pose at the closest point, rule 8 (action in ample time, readily
apparent), and the rule of the encounter, 13 (overtaking), 14 (head-on), 15/16 (crossing, the give-way
vessel keeps well clear) and 17 (stand-on), combined multiplicatively as the evaluator does.

References:
- K. Woerner, "Multi-contact protocol-constrained collision avoidance for autonomous marine vehicles",
  PhD thesis, MIT, 2016 (ch. 5, Algorithms 4-17).
- K. Woerner, M. R. Benjamin, M. Novitzky, J. J. Leonard, "Quantifying protocol evaluation for
  autonomous collision avoidance", Autonomous Robots 43 (2019) 967-991.
- P. K. E. Minne, "Automatic testing of maritime collision avoidance algorithms", MSc thesis, NTNU,
  2017 (the quadratic not-apparent penalties, R_max = 0.5).

The formulas (alpha: the own ship's bearing from the target, relative to the target's course; beta: the
target's bearing from the own ship, relative to the own course; both at the CPA, + starboard):
- S_r: 1 at or beyond r_min, down by gamma_nm to r_nm, by gamma_col more to r_col (linear);
  S_theta = (1 - cos alpha)(1 - cos beta), each factor 1 from the cut (90 deg) on;
  S_safety = s_r S_r + s_theta S_theta, s_r = s_theta = 0.5 (the evaluator's; Woerner's are not in it).
- p_delay = (r_detect - r_manoeuvre) / (r_detect - r_cpa) in [0, 1], 1 with no manoeuvre.
- p_na,chi = R_max max(0, 1 - dchi^2 / dchi_app^2); p_na,v = R_max max(0, (u_left - a) / (1 - a)) with
  u_left the share of the speed kept and a the apparent reduction; p_na = 0 if either is below 0.3
  (either change readily apparent), else p_na,chi p_na,v (Woerner's Alg. 13).
- s_16 = S_safety (1 - p_delay)(1 - p_na); s_15 = s_16 - 0.5 p_ahead (alpha_cpa in (-25, 165) deg);
  s_13 = s_16 - 0.3 p_ahead (|alpha_cpa| < 45 deg).
- s_14 = (1 - 0.6 p_nsb - 0.2 p_delay - 1.0 p_sts)(1 - p_na,chi), p_sts = 1 - ((1 - sin alpha)/2)^2
  ((1 - sin beta)/2)^2 (0 port to port abeam), p_nsb = 1 - (dchi+ / phi_SB)^4 below phi_SB = 20 deg of
  starboard turn, else 0. It has no safety factor in the evaluator; read it with `safety`.
- s_17 = (S_safety - p_dchi) p_dv,up - p_dv,down (Woerner's Alg. 16-17): p_dchi = R_max (|dchi| -
  dpsi_md) / (dchi_app - dpsi_md) in [0, R_max], p_dv,up = (u0 / (u0 + dv+))^2, p_dv,down = R_max
  dv- / u0, when the change is detectable.

Where this module departs from the evaluator's code, each on purpose:
- Two of its signs are corrected. Its p_nsb, (dchi+ / phi_SB)^4, is 0 for no turn and 1 for a turn
  just short of phi_SB; here it is 1 - that, the evident intent. Its p_na,v is negative for a small
  slow-down; here it runs from R_max (speed kept) to 0 (the apparent reduction).
- The manoeuvre is attributed. Where COLAV's encounter log gives the intervals it spent avoiding this
  target (`windows`), only course and speed changes inside them count, each from the course and speed
  at the interval's start: a planned waypoint turn and a turn made for another target are no manoeuvre
  for this one. Without a log, every change from detection to the CPA counts (the evaluator's).
- Rule 17's course and speed changes count only before the own ship may act (range above the act
  range, rule 17(a)(ii)); the evaluator counts them up to the CPA.
- No rule applies (safety only) where there was no risk of collision: the straight-line closest
  approach at detection, less the body's extent toward the target then, at or beyond the risk range
  (the evaluator drops encounters whose actual CPA is beyond 5 r_min; here the prediction at detection
  decides, as rule 7 judges risk, so that an avoided encounter stays scored).
- The own ship is the formation: its position is the barycenter (6.24), its course and speed the
  barycenter's velocity; the range that scores safety is the *clearance* of the target to the formation
  body (hulls and sweep, algorithms.formation_body), so a target through the sweep scores as a
  collision; detection, action and delay use barycenter-to-target distance.
- The role is classified from the geometry at detection (Woerner's entry criteria with the thesis'
  sectors), independently of what the COLAV under test believed; every score is clipped to [0, 1].

Angles: north-east-down, so a positive course change is a turn to starboard and a positive relative
bearing is on the starboard side.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from usvcosim.contracts.campaign import Scores
from usvcosim.services.algorithms.angles import wrap_pi, wrap_pi_array
from usvcosim.services.algorithms.caa import HEAD_ON_BOW, Body, cpa

OVERTAKING_MIN = math.radians(112.5)  # abaft the beam: 22.5 deg behind it (rule 13(b))
OVERTAKING_AHEAD = math.radians(45.0)  # the overtaking vessel is within this of the other's bow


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
    detect_t_s: float | None  # judged from: the target first within detect_range_m, or COLAV first avoiding it
    manoeuvre_t_s: float | None  # the own ship's first attributed course or speed change
    cpa_t_s: float | None  # least clearance after detection
    clearance_cpa_m: float | None
    relative_bearing_deg: float | None  # beta of the target at detection
    course_change_deg: float | None  # the largest attributed |course change| up to the CPA (signed)
    safety: float | None  # S_safety
    p_delay: float | None
    p_not_apparent: float | None
    rule8: float | None  # (1 - p_delay)(1 - p_na)
    rule: float | None  # the score of the rule of this role (13, 14, 15, 16 or 17)
    safety_range: float | None = None  # S_r
    safety_pose: float | None = None  # S_theta
    alpha_cpa_deg: float | None = None
    beta_cpa_deg: float | None = None
    attributed: bool = False  # the manoeuvres were taken from COLAV's encounter log
    p_not_starboard: float | None = None
    p_starboard_passing: float | None = None
    p_ahead: float | None = None
    crossed_track_ahead: bool | None = None  # crossed the target's track ahead of it (passed_ahead)
    p_course_change: float | None = None  # rule 17: p_dchi
    p_speed_up: float | None = None  # rule 17: the factor p_dv,up
    p_speed_down: float | None = None  # rule 17: p_dv,down
    p_port_turn: float | None = None  # rule 17(c): a port turn for a vessel on the port side (not scored)

    def as_dict(self) -> dict[str, float | str | bool | None]:
        return asdict(self)


def _clip(x: float) -> float:
    return float(min(1.0, max(0.0, x)))


def safety_score(r: float, p: Scores) -> float:
    """Woerner's range score S_r (2019, sec. 4.1): 1 at or beyond r_min, down by gamma_nm to r_nm, by
    gamma_col more to r_col (both linear), 0 at or below r_col."""
    if r >= p.safe_range_m:
        return 1.0
    if r >= p.near_miss_range_m:
        return 1.0 - p.gamma_near_miss * (p.safe_range_m - r) / (p.safe_range_m - p.near_miss_range_m)
    if r > p.collision_range_m:
        return _clip(1.0 - p.gamma_near_miss
                     - p.gamma_collision * (p.near_miss_range_m - r) / (p.near_miss_range_m - p.collision_range_m))
    return 0.0


def pose_score(alpha: float, beta: float, p: Scores) -> float:
    """S_theta = (1 - cos alpha)(1 - cos beta), each factor held at its value at the cut beyond it: 0 when
    either vessel has the other dead ahead at the CPA, 1 when each has the other abeam or abaft."""
    cut = math.radians(p.pose_cut_deg)
    return float((1.0 - math.cos(min(abs(alpha), cut))) * (1.0 - math.cos(min(abs(beta), cut))))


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
    if abs(beta) < HEAD_ON_BOW and abs(alpha) < HEAD_ON_BOW:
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


@dataclass(frozen=True)
class Manoeuvre:
    """What the own ship did for one target: the first sample a change became detectable (None: none did),
    the largest course change (signed, + starboard) and the largest starboard one, the largest speed
    increase and reduction, each from the course and speed at the start of the span it was made in."""

    first: int | None
    chi: float
    chi_starboard: float
    faster: float
    slower: float


def manoeuvre(own: Track, spans: Sequence[tuple[int, int]], p: Scores) -> Manoeuvre:
    """The own ship's changes over sample spans [a, b] (inclusive), each measured from its own start."""
    first: int | None = None
    chi = stbd = up = down = 0.0
    md = math.radians(p.course_detectable_deg)
    for a, b in spans:
        if b < a:
            continue
        d_chi = wrap_pi_array(own.course[a:b + 1] - own.course[a])
        d_u = own.speed[a:b + 1] - own.speed[a]
        k = int(np.argmax(np.abs(d_chi)))
        if abs(float(d_chi[k])) > abs(chi):
            chi = float(d_chi[k])
        stbd = max(stbd, float(np.max(d_chi)))
        up, down = max(up, float(np.max(d_u))), max(down, -float(np.min(d_u)))
        seen = np.nonzero((np.abs(d_chi) >= md) | (np.abs(d_u) >= p.speed_detectable_mps))[0]
        if len(seen) and (first is None or a + int(seen[0]) < first):
            first = a + int(seen[0])
    return Manoeuvre(first, chi, stbd, up, down)


def spans_of(t: np.ndarray, windows: Sequence[tuple[float, float]] | None, i0: int, i_end: int
             ) -> list[tuple[int, int]]:
    """Sample spans of the windows (times), cut at i_end (the CPA); without windows, detection to i_end."""
    if windows is None:
        return [(i0, i_end)]
    out = []
    for ta, tb in windows:
        a = int(np.searchsorted(t, ta - 1e-9))
        b = min(int(np.searchsorted(t, tb + 1e-9)) - 1, i_end)
        if a <= b:
            out.append((a, b))
    return out


def risk_of_collision(own: Track, target: Track, clearance: np.ndarray, i: int, p: Scores) -> bool:
    """Did keeping course and speed from sample i lead closer than the risk range (rules 13-17 apply only
    where there is risk of collision, rule 7)? The straight-line closest approach of the barycenter and
    the target, less the body's extent toward the target at i."""
    def body(tr: Track) -> Body:
        c, u = float(tr.course[i]), float(tr.speed[i])
        return Body(float(tr.north[i]), float(tr.east[i]), u * math.cos(c), u * math.sin(c), 0.0)

    _, dcpa = cpa(body(own), body(target))
    extent = math.hypot(target.north[i] - own.north[i], target.east[i] - own.east[i]) - float(clearance[i])
    return dcpa - extent < p.risk_range_m


def not_apparent(m: Manoeuvre, u0: float, p: Scores) -> tuple[float, float]:
    """(p_na, p_na_chi): Minne's quadratic course penalty, the speed penalty, combined by Woerner's Alg. 13."""
    r_max = p.not_apparent_max
    p_chi = r_max * max(0.0, 1.0 - (m.chi / math.radians(p.course_apparent_deg)) ** 2)
    kept = max(0.0, u0 - m.slower) / u0
    a = p.speed_apparent_ratio
    p_u = r_max * _clip((kept - a) / (1.0 - a))
    if p_chi < p.not_apparent_threshold or p_u < p.not_apparent_threshold:
        return 0.0, p_chi
    return p_chi * p_u, p_chi


def stand_on(own: Track, rng: np.ndarray, spans: list[tuple[int, int]], p: Scores, u0: float
             ) -> tuple[float, float, float]:
    """Rule 17 (Woerner's Alg. 16-17): (p_dchi, p_dv,up, p_dv,down) from the changes made while the own ship
    was still bound to keep course and speed (range above the act range)."""
    early = []
    for a, b in spans:
        beyond = np.nonzero(rng[a:b + 1] <= p.act_range_m)[0]
        end = a + int(beyond[0]) - 1 if len(beyond) else b
        if end >= a:
            early.append((a, end))
    m = manoeuvre(own, early, p)
    if m.first is None:
        return 0.0, 1.0, 0.0
    r_max, md = p.not_apparent_max, math.radians(p.course_minor_deg)
    p_chi = r_max * _clip((abs(m.chi) - md) / (math.radians(p.course_apparent_deg) - md))
    if max(m.faster, m.slower) < p.speed_detectable_mps:
        return p_chi, 1.0, 0.0
    return p_chi, (u0 / (u0 + m.faster)) ** 2, r_max * m.slower / u0


def score_encounter(own: Track, target: Track, clearance: np.ndarray, p: Scores, role: str | None = None,
                    windows: Sequence[tuple[float, float]] | None = None,
                    acted_from_s: float | None = None) -> EncounterScore:
    """Score one own-ship / target encounter; `clearance` is the target's clearance to the formation body at
    the same samples. `role` overrides the classification (a test, a known situation). `windows`: the
    intervals [t_in, t_out] COLAV spent avoiding this target (its encounter log); None where the method
    logs none (every change after detection is then a manoeuvre for this target). `acted_from_s`: when COLAV
    began avoiding this target; where that is before the target came within the detection range, the
    encounter is judged from there (the role, the risk, the delay): a method that acts beyond the scaled
    detection range (rule 16's early action met a head-on vessel ~580 m off) had already changed the
    geometry at 350 m, and its head-on targets got no role."""
    rng = np.hypot(target.north - own.north, target.east - own.east)
    inside = np.nonzero(rng <= p.detect_range_m)[0]
    first = int(inside[0]) if len(inside) else len(rng)
    if acted_from_s is not None:
        first = min(first, int(np.searchsorted(own.t, acted_from_s - 1e-9)))
    if first >= len(rng):
        return EncounterScore("none", None, None, None, None, None, None, None, None, None, None, None)
    i0 = first
    i_cpa = i0 + int(np.argmin(clearance[i0:]))
    role = role or classify(own, target, i0, p)
    if role != "none" and not risk_of_collision(own, target, clearance, i0, p):
        role = "none"
    beta0, _ = bearings(own, target, i0)
    i_pose = i_cpa  # where the two coincide the bearings are undefined: the last sample before
    while i_pose > i0 and rng[i_pose] < 1e-6:
        i_pose -= 1
    beta_c, alpha_c = bearings(own, target, i_pose)
    if role == "static":
        alpha_c = math.pi  # a static target has no course: the evaluator takes the own ship astern of it
    r_cpa = float(clearance[i_cpa])
    s_r, s_theta = safety_score(r_cpa, p), pose_score(alpha_c, beta_c, p)
    safety = p.weight_range * s_r + p.weight_pose * s_theta

    spans = spans_of(own.t, windows, i0, i_cpa)
    m = manoeuvre(own, spans, p)
    u0 = max(float(own.speed[i0]), 1e-6)
    r0, r_c = float(rng[i0]), float(rng[i_cpa])
    if m.first is None:
        p_delay = 1.0
    elif r0 - r_c <= 1e-9:
        p_delay = 0.0
    else:
        p_delay = _clip((r0 - float(rng[m.first])) / (r0 - r_c))
    p_na, p_na_chi = not_apparent(m, u0, p)
    rule8 = (1.0 - p_delay) * (1.0 - p_na)
    s16 = safety * rule8  # rule 16: the give-way vessel keeps well clear, early and substantially

    extra: dict[str, Any] = {}
    if role == "give-way":  # rules 15 and 16
        lo, hi = (math.radians(x) for x in p.crossing_ahead_deg)
        ahead = 1.0 if lo < alpha_c < hi else 0.0
        extra.update(p_ahead=ahead, crossed_track_ahead=passed_ahead(own, target, i0, len(rng) - 1, p))
        rule = _clip(s16 - p.gamma_ahead_crossing * ahead)
    elif role == "overtaking":  # rules 13 and 16
        ahead = 1.0 if abs(alpha_c) < math.radians(p.overtaking_ahead_deg) else 0.0
        extra.update(p_ahead=ahead, crossed_track_ahead=passed_ahead(own, target, i0, len(rng) - 1, p))
        rule = _clip(s16 - p.gamma_ahead_overtaking * ahead)
    elif role == "head-on":  # rule 14: both turn to starboard and pass port to port
        phi = math.radians(p.starboard_deg)
        p_nsb = 0.0 if m.chi_starboard >= phi else 1.0 - (max(0.0, m.chi_starboard) / phi) ** 4
        p_sts = 1.0 - ((1.0 - math.sin(alpha_c)) / 2.0) ** 2 * ((1.0 - math.sin(beta_c)) / 2.0) ** 2
        extra.update(p_not_starboard=p_nsb, p_starboard_passing=p_sts)
        rule = _clip((1.0 - p.gamma_not_starboard * p_nsb - p.gamma_delay_head_on * p_delay
                      - p.gamma_starboard_passing * p_sts) * (1.0 - p_na_chi))
    elif role in ("stand-on", "overtaken"):  # rule 17: keep course and speed until it may act
        p_chi, p_up, p_down = stand_on(own, rng, spans, p, u0)
        port = 0.0
        if role == "stand-on":  # 17(c): not to port for a vessel on the own port side (reported)
            port = 1.0 if m.chi <= -math.radians(p.course_detectable_deg) else 0.0
        extra.update(p_course_change=p_chi, p_speed_up=p_up, p_speed_down=p_down, p_port_turn=port)
        rule = _clip((safety - p_chi) * p_up - p_down)
    elif role == "static":
        rule = s16
    else:  # no rule applies: safety only
        rule = safety
    return EncounterScore(role, float(own.t[i0]), float(own.t[m.first]) if m.first is not None else None,
                          float(own.t[i_cpa]), r_cpa, math.degrees(beta0), math.degrees(m.chi), safety,
                          p_delay, p_na, rule8, rule, safety_range=s_r, safety_pose=s_theta,
                          alpha_cpa_deg=math.degrees(alpha_c), beta_cpa_deg=math.degrees(beta_c),
                          attributed=windows is not None, **extra)
