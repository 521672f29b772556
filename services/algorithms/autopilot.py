"""The autopilot of thesis chapter 4: reference models, heading / surge / yaw-rate control and
water-jet allocation. Pure numerics, no I/O.

Sign notes (derived from the plant's force model, eqs. 3.17-3.18, not copied from 4.6/4.16b):
* (4.6) is used as r_d = psi_dot_d - sat(k_f * (psi - psi_d)), i.e. with the heading error taken
  as actual minus desired (Wiig et al. 2020's convention); with the thesis's psi_tilde = psi_d - psi
  the printed minus sign would turn the vessel away from its reference.
* (4.16b): tau_r = l_x tau_v with l_x < 0, so the moment's sign is opposite to delta's. We allocate
  with tau_v = tau_r / l_x, T = sqrt(tau_u^2 + tau_v^2) / 2 (4.16a) and delta = atan2(tau_v, tau_u),
  which is (4.16b) with the sign set by tau_v (= -sign(tau_r)), consistent with the FMU.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from usvcosim.contracts.scenario import Autopilot as Gains
from usvcosim.contracts.scenario import ReferenceModel
from usvcosim.contracts.vessel import VesselParameters
from usvcosim.services.algorithms.angles import wrap_pi


def saturate(x: float, limit: float) -> float:
    """sat() of eq. 4.7."""
    return max(-limit, min(limit, x))


def yaw_rate_command(heading: float, psi_d: float, psi_d_dot: float, gains: Gains) -> float:
    """r_d of the heading controller (4.6)-(4.7), the error taken as actual - desired (module docstring)."""
    return psi_d_dot - saturate(gains.k_heading * wrap_pi(heading - psi_d), gains.yaw_rate_limit_rps)


def course_to_heading(course_rad: float, surge_mps: float, sway_mps: float) -> float:
    """psi_d = chi_d - beta_c, beta_c = atan(v / u), eq. 4.5 (atan2 keeps it defined at u = 0)."""
    return course_rad - math.atan2(sway_mps, surge_mps)


class SecondOrderFilter:
    """Reference model y/r = w^2 / (s^2 + 2 zeta w s + w^2) (4.9, 4.15) in state-space form
    x = [y, y_dot] (4.12-4.13), advanced with forward Euler (4.14)."""

    def __init__(self, model: ReferenceModel, y0: float = 0.0, angle: bool = False):
        self.omega = model.omega_rps
        self.zeta = model.zeta
        self.y = y0
        self.y_dot = 0.0
        self.angle = angle

    def step(self, r: float, h: float) -> tuple[float, float, float]:
        """Returns (y[n], y_dot[n], y_ddot[n]) and advances to n+1 (4.14a-b)."""
        if self.angle:  # take the short way round: filter the wrapped error
            r = self.y + wrap_pi(r - self.y)
        w, z = self.omega, self.zeta
        y, yd = self.y, self.y_dot
        ydd = -w * w * y - 2.0 * z * w * yd + w * w * r  # (4.14a): x_dot = A x + B r
        self.y = y + h * yd  # (4.14b)
        self.y_dot = yd + h * ydd
        return y, yd, ydd


@dataclass
class AutopilotOutput:
    throttle: float
    nozzle: float
    surge_ref_mps: float
    heading_ref_rad: float
    yaw_rate_ref_rps: float
    tau_u_n: float
    tau_r_nm: float
    thrust_per_jet_n: float
    nozzle_angle_rad: float


class Autopilot:
    """Heading and surge autopilot of one vessel (thesis ch. 4)."""

    def __init__(self, gains: Gains, vessel: VesselParameters, step_s: float,
                 initial_surge_mps: float, initial_heading_rad: float):
        self.g = gains
        self.p = vessel
        self.h = step_s
        self.surge_ref = SecondOrderFilter(gains.surge_ref, initial_surge_mps)
        self.heading_ref = SecondOrderFilter(gains.heading_ref, initial_heading_rad, angle=True)
        self.yaw_rate_ref = SecondOrderFilter(gains.yaw_rate_ref, 0.0)
        self.int_surge = 0.0
        self.int_yaw_rate = 0.0

    def F_u(self, u: float, v: float, r: float) -> float:
        """Eq. 3.9a."""
        p = self.p
        return v * r + (p.X_u * u + p.X_uu * abs(u) * u + p.X_uuu * u**3) / p.mass_kg

    def F_r(self, v: float, r: float) -> float:
        """Eq. 3.9c."""
        p = self.p
        return (p.N_v * v + p.N_r * r + p.N_rr * abs(r) * r + p.N_rrr * r**3) / p.inertia_z_kgm2

    def step(self, surge_setpoint: float, heading_setpoint: float, heading: float, u: float, v: float,
             r: float) -> AutopilotOutput:
        g, p, h = self.g, self.p, self.h
        # reference models (4.9-4.15)
        u_d, u_d_dot, _ = self.surge_ref.step(surge_setpoint, h)
        psi_d, psi_d_dot, _ = self.heading_ref.step(heading_setpoint, h)
        r_cmd = yaw_rate_command(heading, psi_d, psi_d_dot, g)  # the heading controller (4.6)-(4.7)
        r_d, r_d_dot, _ = self.yaw_rate_ref.step(r_cmd, h)
        # surge and yaw-rate controllers with optional integral action (4.1), (4.4)
        e_u, e_r = u - u_d, r - r_d
        tau_u = p.mass_kg * (u_d_dot - self.F_u(u, v, r) - g.k_p_surge * e_u - g.k_i_surge * self.int_surge)
        tau_r = p.inertia_z_kgm2 * (r_d_dot - self.F_r(v, r) - g.k_p_yaw_rate * e_r
                                    - g.k_i_yaw_rate * self.int_yaw_rate)
        throttle, nozzle, thrust, delta, saturated = self.allocate(tau_u, tau_r, u)
        # integrate only while the actuators are not saturated (anti-windup)
        if not saturated:
            self.int_surge += h * e_u
            self.int_yaw_rate += h * e_r
        return AutopilotOutput(throttle, nozzle, u_d, psi_d, r_d, tau_u, tau_r, thrust, delta)

    def allocate(self, tau_u: float, tau_r: float, u: float) -> tuple[float, float, float, float, bool]:
        """Force and moment -> (throttle, nozzle, T, delta, saturated), eqs. 4.16-4.17, 3.11, 3.15."""
        p = self.p
        tau_v = tau_r / p.lever_x_m  # from (3.18)
        push = max(tau_u, 0.0)  # the jets cannot pull (reverse buckets stay raised)
        thrust = 0.5 * math.hypot(push, tau_v)  # (4.16a)
        delta = math.atan2(tau_v, push) if thrust > 0.0 else 0.0  # (4.16b)
        saturated = abs(delta) > p.nozzle_max_rad
        delta = saturate(delta, p.nozzle_max_rad)
        rpm = p.rpm_for_thrust(thrust, u)  # (4.17)
        throttle = (rpm - p.rpm_min) / (p.rpm_max - p.rpm_min)  # inverse of (3.11)
        nozzle = 0.5 + delta / (2.0 * p.nozzle_max_rad)  # inverse of (3.15)
        saturated = saturated or rpm <= p.rpm_min or rpm >= p.rpm_max
        return min(max(throttle, 0.0), 1.0), min(max(nozzle, 0.0), 1.0), thrust, delta, saturated
