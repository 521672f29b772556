"""Whether the sampled autopilot is stable at a step h: spectral radii of its 2x2 discrete loops, in
plain floats (the scenario contract refuses a step that makes one reach 1; contracts.scenario,
`Autopilot.unstable_at`). Each bound is one loop's own: necessary, not sufficient (the loops are
cascaded through a saturating nozzle)."""

from __future__ import annotations

import math
from collections.abc import Callable


def euler_step_radius(p: float, q: float, h: float) -> float:
    """Spectral radius of one forward-Euler step x[n+1] = (I + h M) x[n] of a second-order system whose
    characteristic polynomial is lambda^2 + p lambda + q: max |1 + h lambda| over its roots. From the
    roots, not from I + h M's own eigenvalues: at a double root (zeta = 1) those carry an error of
    ~sqrt(machine epsilon), which for a step of 1e-9 s put the radius above 1 and refused it as unstable."""
    disc = p * p - 4.0 * q
    if disc < 0.0:  # a complex pair -p/2 +- i sqrt(-disc)/2
        return math.hypot(1.0 - h * p / 2.0, h * math.sqrt(-disc) / 2.0)
    root = math.sqrt(disc)
    return max(abs(1.0 + h * (-p + root) / 2.0), abs(1.0 + h * (-p - root) / 2.0))


def longest_stable_step(radius: Callable[[float], float], upper: float) -> float:
    """The step h at which `radius(h)` reaches 1, by bisection on (0, upper] (stable for small h)."""
    lo, hi = 0.0, upper
    for _ in range(60):
        mid = (lo + hi) / 2.0
        lo, hi = (mid, hi) if radius(mid) < 1.0 else (lo, mid)
    return lo


def euler_radius(omega: float, zeta: float, h: float) -> float:
    """Spectral radius of one forward-Euler step (4.14b) of the reference model (4.9)/(4.15),
    x[n+1] = (I + h A) x[n] with A = [[0, 1], [-w^2, -2 zeta w]] (4.12): the filter is stable only while
    it is below 1, i.e. h < 2 zeta / w (zeta < 1) or h < 2 / (w (zeta + sqrt(zeta^2 - 1))) (zeta >= 1)."""
    return euler_step_radius(2.0 * zeta * omega, omega * omega, h)


def loop_radius(k_p: float, k_i: float, h: float) -> float:
    """Spectral radius of a surge or yaw-rate loop (4.1)/(4.4) sampled every h: the feedback-linearising
    force is held over the step and the reference advanced by Euler (4.14b), so the error follows
    e[n+1] = (1 - h k_p) e[n] - h k_i z[n], z[n+1] = z[n] + h e[n] (to first order in h): I + h M with
    M = [[-k_p, -k_i], [1, 0]], whose characteristic polynomial is lambda^2 + k_p lambda + k_i."""
    if k_i == 0.0:  # no integrator state
        return abs(1.0 - h * k_p)
    return euler_step_radius(k_p, k_i, h)
