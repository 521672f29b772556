"""Simulation-based MPC (SB-MPC) for the formation: T. A. Johansen, T. Perez, A. Cristofaro, "Ship collision
avoidance and COLREGS compliance using simulation-based control behavior selection with predictive hazard
assessment", IEEE Trans. Intelligent Transportation Systems 17(12), 2016, 3407-3422. `colav.method = "sbmpc"`.

A finite set of control behaviours k - a course offset chi_ca^k to the guidance course and a propulsion
(speed) factor P^k - is each simulated over the horizon T against the obstacles' predicted motion, and the
behaviour of least hazard is taken (the paper's eqs. 5-6):

    H^k = max_i max_{t in D} ( C_i^k(t) R_i^k(t) + kappa mu_i^k(t) + lambda tau_i^k(t) ) + f(P^k, chi^k) + g(P^k, chi^k)

* D: the prediction times t0 + n dt, n = 1 .. T / dt.
* R_i^k(t) = (d_i^safe / d_i^k(t))^q / |t - t0|^p where d_i^k(t) <= d_i^safe, else 0: the collision risk
  factor (eq. 7), time-discounted (p) and distance-sharpened (q). d is centre to centre, d_i^safe the safety
  distance beyond both bodies (d_safe + R_formation + R_i), and d is taken no smaller than the contact
  distance R_formation + R_i (a predicted contact is the worst case, not an infinity).
* C_i^k(t) = K_coll |v_0^k(t) - v_i(t)|^2: the cost of a collision, the kinetic energy of the relative
  velocity (eq. 8).
* mu_i^k(t) in {0, 1}: COLREGS violated (eqs. 9-10): CLOSE (d <= d_close) and either the obstacle is
  HEAD-ON and on the own ship's STARBOARD side (the own ship turned to port: rule 14), or it CROSSES from
  starboard (rules 15-16: the own ship would cross ahead of it) and is not OVERTAKING the own ship (rule
  13). The situation flags are evaluated on the predicted geometry of each behaviour at each time, with the
  sector angles phi_AH, phi_OT, phi_HO, phi_CR. This project adds the passing each situation asks for,
  wherever it happens within d_init (the CLOSE test alone let a hard turn to port pass a head-on vessel,
  or cross ahead of one crossing from starboard, farther than d_close): with the role of the obstacle
  when the behaviour is chosen (by the rules' definitions, caa.rule_situation), a head-on vessel passed on the
  starboard side at the closest approach, and a vessel crossing from starboard whose bow the formation
  crosses (ahead of its beam, to its starboard), are violations too.
* tau_i^k(t) in {0, 1}: the transitional cost (eq. 6's lambda term). This project's form: CLOSE and the
  obstacle on the other side of the own ship than the behaviour chosen at the last decision predicts at
  that time - a behaviour that would change the side on which an obstacle is passed mid-encounter. Off
  by default (lambda = 0, `k_transition`).
* This project's addition for rule 17: while a vessel that the formation stands on for (crossing from port,
  or overtaking it: caa.rule_situation) is farther than d_close, the formation trusts it to give way: its
  predicted collision risk does not count, and every behaviour but the nominal one costs kappa_stand_on
  (17(a)(i): keep course and speed). Within d_close its risk counts again and the formation acts as the
  costs say (17(a)(ii), (b)). The paper's predictions assume the obstacles keep their velocity, so a give-way
  vessel that will act looks like a collision ahead: without this the formation turned away at once.
* f(P, chi) = k_P (1 - P) + k_chi chi^2: leaving the nominal speed and course (eq. 11), k_chi larger to port
  than to starboard (the COLREGS' preference for starboard turns).
* g(P, chi) = k_dP |P - P_last| + k_dchi (chi - chi_last)^2: the hysteresis on the chosen behaviour (eq. 12),
  k_dchi larger for a change to port.

The formation is its own ship: its barycenter, mean velocity and the radius of the circle that holds both
hulls and the sweep. Its predicted motion for a behaviour turns from its course onto chi_d + chi_ca the
short way on the path's circle R_c (6.58) at P U_d, then holds it (the formation guidance's inscribed
circles); the obstacles keep their velocity (3.20). The behaviour is chosen again every `period_s` (the
paper's update interval) while an obstacle is within `d_init_m`; between decisions the absolute course
and speed chosen are held. Speed factors below the paper's 0 and -1 (stop, full reverse) are not offered:
the built-in water jets never stop pushing (1.27 m/s at idle) and cannot reverse.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from usvcosim.contracts.scenario import Scenario
from usvcosim.services.algorithms.angles import wrap_pi_array
from usvcosim.services.algorithms.caa import Body, cpa, rule_situation
from usvcosim.services.algorithms.colav_method import (
    ColavDecision,
    ColavInput,
    ColavMethod,
    Encounter,
    offset_decision,
)

DEG = math.pi / 180.0


class SbmpcParameters(BaseModel):
    """The `[colav.methods.sbmpc]` table. The behaviour set is the paper's; sector angles, q, K_coll, kappa and
    the f and g weights are those of the NTNU Autosea implementations of the paper (Hagen, Kufoalor;
    colav-simulator); lambda, kappa_stand_on and k_chi to port are this project's (each says why); the
    distances are scaled to the formation (its circle of ~25 m radius, d_ca = 345 m of the thesis)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_default=True)

    horizon_s: float = Field(300.0, gt=0.0, le=1200.0, description="T: the prediction horizon")
    prediction_step_s: float = Field(2.5, gt=0.0, le=30.0, description="dt: the prediction's sampling")
    period_s: float = Field(5.0, gt=0.0, le=60.0, description="The behaviour is chosen again this often")
    course_offsets_deg: list[float] = Field(
        default_factory=lambda: [-90.0, -75.0, -60.0, -45.0, -30.0, -15.0, 0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 90.0],
        min_length=1, description="chi_ca: offsets to the guidance course (the paper's set); must include 0")
    speed_factors: list[float] = Field(default_factory=lambda: [1.0, 0.75, 0.5], min_length=1,
                                       description="P: factors of the mission speed (must include 1)")
    d_init_m: float = Field(1000.0, gt=0.0, description="SB-MPC is active while an obstacle is this close")
    d_close_m: float = Field(400.0, gt=0.0, description="d_close: COLREGS apply within (CLOSE)")
    d_safe_m: float = Field(100.0, gt=0.0, description="d_safe: the safety distance beyond both bodies (the "
                            "formation passes its targets ~100 m clear with the thesis's method; 50 m came within "
                            "metres of Imazu's multi-target situations)")
    p: float = Field(1.0, ge=0.5, description="p >= 1/2: the time discount of the collision risk (eq. 7)")
    q: float = Field(4.0, ge=1.0, description="q >= 1: the distance exponent of the collision risk (eq. 7)")
    k_coll: float = Field(0.5, gt=0.0, description="K_coll of the collision cost (eq. 8)")
    kappa: float = Field(3.0, ge=0.0, description="kappa: the cost of a COLREGS violation")
    kappa_stand_on: float = Field(1.0, ge=0.0, description="The cost of leaving the nominal behaviour while a "
                                  "vessel the formation stands on for is beyond d_close (rule 17(a)(i)); this "
                                  "project's, below kappa: giving way to another vessel outranks standing on")
    k_transition: float = Field(0.0, ge=0.0, description="lambda: the transitional cost; 0 by default (on, the "
                                "side a collision course predicts flips at the contact, and every first manoeuvre "
                                "was delayed until the contact was too near to turn away from)")
    k_p: float = Field(2.5, ge=0.0, description="k_P: the cost of leaving the nominal speed")
    k_chi_starboard: float = Field(1.3, ge=0.0, description="k_chi of a course offset to starboard (per rad^2)")
    k_chi_port: float = Field(3.0, ge=0.0, description="k_chi of a course offset to port (per rad^2): this "
                              "project's, above starboard's (the COLREGS prefer a starboard turn; the "
                              "implementations weigh both 1.3)")
    k_dp: float = Field(2.0, ge=0.0, description="k_dP: the hysteresis on a change of speed factor")
    k_dchi_starboard: float = Field(0.9, ge=0.0, description="k_dchi of a change of offset to starboard")
    k_dchi_port: float = Field(1.2, ge=0.0, description="k_dchi of a change of offset to port")
    phi_ah_deg: float = Field(68.5, gt=0.0, lt=180.0, description="phi_AH: an obstacle ahead")
    phi_ot_deg: float = Field(68.5, gt=0.0, lt=180.0, description="phi_OT: overtaking")
    phi_ho_deg: float = Field(22.5, gt=0.0, lt=90.0, description="phi_HO: head-on")
    phi_cr_deg: float = Field(68.5, gt=0.0, lt=180.0, description="phi_CR: crossing")

    @field_validator("course_offsets_deg")
    @classmethod
    def _nominal_course(cls, v: list[float]) -> list[float]:
        if 0.0 not in v or any(abs(x) > 180.0 for x in v):
            raise ValueError("needs the nominal offset 0 and offsets within +-180 deg")
        return sorted(set(v), key=lambda x: (abs(x), -x))  # nominal first, then starboard before port

    @field_validator("speed_factors")
    @classmethod
    def _nominal_speed(cls, v: list[float]) -> list[float]:
        if 1.0 not in v or any(not 0.0 < x <= 1.0 for x in v):
            raise ValueError("needs the nominal factor 1 and factors in (0, 1]")
        return sorted(set(v), reverse=True)


def predict_own(system: Body, course: float, courses: np.ndarray, speeds: np.ndarray, turn_radius_m: float,
                t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The formation's predicted (north, east, velocity north, velocity east), shape (behaviour, time): from
    `course` onto each behaviour's course the short way on the circle R_c at its speed, then straight."""
    u = speeds[:, None]
    turn = wrap_pi_array(courses - course)
    sign = np.where(turn >= 0.0, 1.0, -1.0)[:, None]
    omega = u / turn_radius_m
    t_turn = np.abs(turn)[:, None] / omega
    on_arc = t[None, :] < t_turn
    tt = np.minimum(t[None, :], t_turn)
    heading = course + sign * omega * tt
    s0, c0 = math.sin(course), math.cos(course)
    arc_n = sign * turn_radius_m * (np.sin(heading) - s0)
    arc_e = -sign * turn_radius_m * (np.cos(heading) - c0)
    straight = np.where(on_arc, 0.0, t[None, :] - t_turn)
    ch, sh = np.cos(heading), np.sin(heading)
    north = system.north_m + arc_n + u * straight * ch
    east = system.east_m + arc_e + u * straight * sh
    return north, east, u * ch, u * sh


class Sbmpc(ColavMethod):
    """SB-MPC (Johansen et al. 2016) as a COLAV method of the formation."""

    name = "sbmpc"
    Parameters = SbmpcParameters

    def __init__(self, parameters: BaseModel, scenario: Scenario):
        super().__init__(parameters, scenario)
        if not isinstance(parameters, SbmpcParameters):
            raise TypeError("Sbmpc takes SbmpcParameters")
        self.p = parameters
        self.turn_radius_m = scenario.trajectory.inscribed_radius_m
        self.static_speed_mps = scenario.colav.static_speed_mps
        offsets = np.array(parameters.course_offsets_deg) * DEG
        factors = np.array(parameters.speed_factors)
        self.offsets = np.repeat(offsets, len(factors))  # behaviour k: (offset, factor), nominal first
        self.factors = np.tile(factors, len(offsets))
        self.t = np.arange(1, int(round(parameters.horizon_s / parameters.prediction_step_s)) + 1
                           ) * parameters.prediction_step_s
        self.last = 0  # the behaviour chosen last (index; 0 = nominal)
        self.next_decision = -math.inf
        self.held = ColavDecision()
        self.log: list[Encounter] = []
        self._open: dict[str, Encounter] = {}

    # --- the hazard (eqs. 5-12) ----------------------------------------------------------------------
    def hazard(self, system: Body, course: float, desired: float, speed: float, obstacles: list[Body]
               ) -> tuple[np.ndarray, np.ndarray]:
        """(H^k per behaviour, the max_t term per behaviour and obstacle) for the formation `system`,
        turning from `course`, the guidance course `desired` and the mission speed `speed`."""
        p = self.p
        courses = wrap_pi_array(desired + self.offsets)
        n, e, vn, ve = predict_own(system, course, courses, speed * self.factors, self.turn_radius_m, self.t)
        o = np.array([(b.north_m, b.east_m, b.velocity_north, b.velocity_east, b.radius_m) for b in obstacles])
        on = o[:, 0, None, None] + o[:, 2, None, None] * self.t  # (obstacle, 1, time)
        oe = o[:, 1, None, None] + o[:, 3, None, None] * self.t
        ovn, ove = o[:, 2, None, None], o[:, 3, None, None]
        dn, de = on - n[None], oe - e[None]  # obstacle relative to the formation (obstacle, behaviour, time)
        d = np.hypot(dn, de)
        contact = system.radius_m + o[:, 4, None, None]
        d_safe = p.d_safe_m + contact
        risk = np.where(d <= d_safe, (d_safe / np.maximum(d, contact)) ** p.q / self.t ** p.p, 0.0)  # (7)
        cost = p.k_coll * ((vn[None] - ovn) ** 2 + (ve[None] - ove) ** 2)  # (8)
        close = d <= p.d_close_m
        heading = np.arctan2(ve, vn)[None]
        bearing = wrap_pi_array(np.arctan2(de, dn) - heading)  # of the obstacle from the formation's heading
        starboard = bearing > 0.0
        v_own = np.hypot(vn, ve)[None]
        v_obs = np.hypot(ovn, ove)
        dot = vn[None] * ovn + ve[None] * ove
        overtaken = (dot > math.cos(p.phi_ot_deg * DEG) * v_own * v_obs) & (v_own < v_obs)
        ahead = (vn[None] * dn + ve[None] * de) > math.cos(p.phi_ah_deg * DEG) * v_own * np.maximum(d, 1e-9)
        head_on = (v_obs > 0.05) & (dot < -math.cos(p.phi_ho_deg * DEG) * v_own * v_obs) & ahead
        relative_course = wrap_pi_array(np.arctan2(ove, ovn) - heading)
        crossed = (dot < math.cos(p.phi_cr_deg * DEG) * v_own * v_obs) & starboard & (relative_course < 0.0)
        violation = close & ((starboard & head_on) | (crossed & ~overtaken))  # (9)-(10)
        # the situation when the decision is taken (by the rules' definitions), as COLREGS fix a role
        # once risk of collision exists, and the passing it must give, wherever it happens in the prediction
        roles = [rule_situation(system, b, self.static_speed_mps, speed) for b in obstacles]
        reach = d <= p.d_init_m
        nearest = np.argmin(d, axis=2)[..., None]
        passed_starboard = np.take_along_axis(starboard, nearest, axis=2)[..., 0]
        head_on_rule = np.array([r == "head-on" for r in roles])[:, None] & passed_starboard  # rule 14
        obs_heading = np.arctan2(ove, ovn)
        seen_from_obstacle = wrap_pi_array(np.arctan2(-de, -dn) - obs_heading)  # the formation, from its bow
        ahead_of_it = np.abs(seen_from_obstacle) < math.pi / 2
        crossing_rule = np.array([r == "give-way" for r in roles])[:, None] & (
            reach & ahead_of_it & (seen_from_obstacle > 0.0)).any(axis=2)  # rule 15: ahead of it, to its starboard
        violation = violation | (head_on_rule | crossing_rule)[..., None]
        transition = close & (starboard != starboard[:, self.last:self.last + 1, :])  # lambda tau
        standing_on = np.array([r in ("stand-on", "overtaken") and math.hypot(
            b.north_m - system.north_m, b.east_m - system.east_m) > p.d_close_m for r, b in zip(roles, obstacles,
                                                                                               strict=True)])
        risk = np.where(standing_on[:, None, None], 0.0, risk)  # 17(a)(i): the give-way vessel is trusted
        term = (cost * risk + p.kappa * violation + p.k_transition * transition).max(axis=2)  # max over t
        term[standing_on, 1:] += p.kappa_stand_on  # and deviating from course and speed costs
        chi, last_chi = self.offsets, self.offsets[self.last]
        k_chi = np.where(chi >= 0.0, p.k_chi_starboard, p.k_chi_port)
        change = chi - last_chi
        k_dchi = np.where(change >= 0.0, p.k_dchi_starboard, p.k_dchi_port)
        f = p.k_p * (1.0 - self.factors) + k_chi * chi ** 2  # (11)
        g = p.k_dp * np.abs(self.factors - self.factors[self.last]) + k_dchi * change ** 2  # (12)
        return term.max(axis=0) + f + g, term

    # --- one step -----------------------------------------------------------------------------------
    def decide(self, view: ColavInput) -> ColavDecision:
        system, t = view.system, view.t_s
        names = [name for name, o in view.tracks.items()
                 if math.hypot(o.north_m - system.north_m, o.east_m - system.east_m) <= self.p.d_init_m]
        if not names:
            self.last, self.next_decision, self.held = 0, -math.inf, ColavDecision()
            self._close(t, [])
            return self.held
        if t + 1e-9 < self.next_decision:
            return self.held
        self.next_decision = t + self.p.period_s
        desired = view.route.desired_course_rad
        course = system.course if system.speed > 0.5 else desired
        obstacles = [view.tracks[name] for name in names]
        total, term = self.hazard(system, course, desired, view.mission_speed_mps, obstacles)
        best = int(np.argmin(total))  # the first of equal hazards: nominal, then the smaller offsets
        self.last = best
        chi, factor = float(self.offsets[best]), float(self.factors[best])
        log = {"hazard": round(float(total[best]), 6), "hazard_nominal": round(float(total[0]), 6),
               "course_offset_deg": round(chi / DEG, 6), "speed_factor": factor}
        if best == 0:
            self.held = ColavDecision(log=log)
            self._close(t, [])
            return self.held
        # the obstacles it acts for: those with a hazard under the nominal behaviour, the worst first
        acting = sorted((i for i in range(len(names)) if term[i, 0] > 0.0), key=lambda i: -term[i, 0])
        primary = names[acting[0]] if acting else names[int(np.argmax(term[:, best]))]
        target = view.tracks[primary]
        role = rule_situation(system, target, self.static_speed_mps, view.mission_speed_mps)
        t_cpa, _ = cpa(system, target)
        self.held = offset_decision(view, chi, factor)
        turn = self.held.turn
        self.held.obstacle, self.held.colregs, self.held.t_cpa_s, self.held.log = primary, role, t_cpa, log
        self.held.distance_m = math.hypot(target.north_m - system.north_m, target.east_m - system.east_m)
        taking_part = [names[i] for i in acting] or [primary]
        for name in taking_part:
            enc = self._open.get(name)
            if enc is None or enc.turn != turn:
                if enc is not None:
                    enc.t_out = round(t, 6)
                role_now = rule_situation(system, view.tracks[name], self.static_speed_mps, view.mission_speed_mps)
                enc = self._open[name] = Encounter(name, role_now, turn, False, round(t, 6))
                self.log.append(enc)
        self._close(t, taking_part)
        return self.held

    def _close(self, t: float, keep: list[str]) -> None:
        for name in [n for n in self._open if n not in keep]:
            self._open.pop(name).t_out = round(t, 6)

    def encounters(self) -> list[Encounter]:
        return self.log
