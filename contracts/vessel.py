"""Odin/Frigg vessel parameters: the one definition shared by the plant FMU and the controller.

Hull values are thesis Appendix A in Fossen's sign convention (damping derivatives negative).
Appendix A prints N_r = 1281; read as a magnitude, so N_r = -1281 here: the linear yaw damping
must stabilise (with N_r > 0 the linear part of eq. 3.9c would pump energy into yaw).

FFI withholds the water-jet coefficients a_i, b_i of eqs. 3.13-3.14; ours are chosen so that
  * the equilibrium surge with both jets at 1096 RPM, nozzle centred, is 10 kn = 5.144 m/s
    (the operating point the curve fit was made at, thesis 3.2), i.e. alpha(1096)·g(10 kn) equals
    the hull drag -X_u·u - X_|u|u·u² at u = 5.144 m/s;
  * alpha(rpm) = b0 + b1·rpm + b2·rpm² rises over [400, 2000] RPM;
  * g(u_kn) = a0 + a1·u_kn + a2·u_kn² falls mildly with speed (1.0 at rest, 0.90 at 10 kn).
Rate limits (3.12, 3.16), chosen: 400 RPM/s (idle to full in 4 s), 20 deg/s on the nozzle.
"""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict

KNOTS_PER_MPS = 3600.0 / 1852.0


class VesselParameters(BaseModel):
    """Hull (eqs. 3.3-3.9, Appendix A) and linked water jets (eqs. 3.11-3.19)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    length_m: float = 10.5  # length over all (thesis 1.1: Odin and Frigg are 10.5 m)
    beam_m: float = 3.5  # beam (not given in the thesis; assumed), for drawing the hulls to scale
    mass_kg: float = 4900.14
    inertia_z_kgm2: float = 20928.0
    X_u: float = -50.0
    Y_v: float = -2000.0
    Y_r: float = 0.0
    N_v: float = 0.0
    N_r: float = -1281.0
    X_uu: float = -143.0  # X_{|u|u}
    Y_vv: float = -4000.0  # Y_{|v|v}
    N_rr: float = -100000.44  # N_{|r|r}
    X_uuu: float = 0.0
    Y_vvv: float = 0.0
    N_rrr: float = 0.0
    lever_x_m: float = -3.82  # l_x, both jets
    lever_y_m: float = 0.475  # l_y,starboard = -l_y,port
    a0: float = 1.0
    a1: float = -0.008
    a2: float = -0.0002
    b0: float = -344.0
    b1: float = 0.0
    b2: float = 0.004025
    rpm_min: float = 400.0
    rpm_max: float = 2000.0
    rpm_rate_per_s: float = 400.0
    nozzle_max_rad: float = math.radians(27.0)
    nozzle_rate_rps: float = math.radians(20.0)

    def speed_factor(self, surge_mps: float) -> float:
        """g(u_kn) = a0 + a1·u_kn + a2·u_kn², the speed polynomial of eq. 3.13."""
        u_kn = surge_mps * KNOTS_PER_MPS
        return self.a0 + self.a1 * u_kn + self.a2 * u_kn * u_kn

    def alpha(self, rpm: float) -> float:
        """alpha_rpm(ω) = b0 + b1·ω + b2·ω², eq. 3.14."""
        return self.b0 + self.b1 * rpm + self.b2 * rpm * rpm

    def thrust_per_jet(self, rpm: float, surge_mps: float) -> float:
        """T = 0.5·alpha(ω)·g(u_kn), eq. 3.13 (never negative)."""
        return max(0.0, 0.5 * self.alpha(rpm) * self.speed_factor(surge_mps))

    def rpm_for_thrust(self, thrust_per_jet_n: float, surge_mps: float) -> float:
        """Inverse of eqs. 3.13-3.14 for ω, eq. 4.17 (positive root), clamped to [ω_min, ω_max]."""
        g = max(self.speed_factor(surge_mps), 1e-6)
        target_alpha = 2.0 * max(thrust_per_jet_n, 0.0) / g
        if self.b2 == 0.0:
            rpm = (target_alpha - self.b0) / self.b1
        else:
            disc = self.b1 * self.b1 - 4.0 * self.b2 * (self.b0 - target_alpha)
            rpm = (-self.b1 + math.sqrt(max(disc, 0.0))) / (2.0 * self.b2)
        return min(max(rpm, self.rpm_min), self.rpm_max)

    def surge_drag(self, surge_mps: float) -> float:
        """Hull resistance in surge, -(X_u·u + X_|u|u·|u|·u + X_uuu·u³) (eq. 3.9a)."""
        u = surge_mps
        return -(self.X_u * u + self.X_uu * abs(u) * u + self.X_uuu * u**3)

    def steady_surge(self, rpm: float) -> float:
        """The surge both jets hold at `rpm`, nozzle centred, in still water: 2·T(ω, u) = drag(u) (eqs.
        3.13, 3.17, 3.9a) by bisection; at ω_min the slowest the vessel sails with its jets engaged."""
        lo, hi = 0.0, 50.0
        for _ in range(60):
            mid = (lo + hi) / 2.0
            lo, hi = (mid, hi) if 2.0 * self.thrust_per_jet(rpm, mid) > self.surge_drag(mid) else (lo, mid)
        return lo

    def trim_rpm(self, surge_mps: float) -> float:
        """Shaft speed at which both jets, nozzle centred, hold `surge_mps` in still water: 2·T(ω, u)
        = drag(u) (eqs. 3.13, 3.17 with δ = 0, 3.9a); ω_min at rest."""
        return self.rpm_for_thrust(0.5 * max(self.surge_drag(surge_mps), 0.0), surge_mps)


ODIN_FRIGG = VesselParameters()
