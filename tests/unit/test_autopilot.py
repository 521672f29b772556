"""The thesis ch. 4 autopilot against closed forms and against the plant's own force model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import open_plant

from usvcosim.contracts import stability
from usvcosim.contracts.scenario import Autopilot as Gains
from usvcosim.contracts.scenario import ReferenceModel
from usvcosim.contracts.vessel import ODIN_FRIGG as P
from usvcosim.fmus.instance import UnzippedFmu
from usvcosim.services.algorithms.autopilot import (
    Autopilot,
    SecondOrderFilter,
    course_to_heading,
    saturate,
    wrap_pi,
)


def test_wrap_pi_range():
    for a in np.linspace(-20, 20, 401):
        w = wrap_pi(a)
        assert -math.pi < w <= math.pi
        assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
    assert wrap_pi(math.pi) == math.pi and wrap_pi(-math.pi) == math.pi


def test_reference_model_matches_the_critically_damped_closed_form():
    """(4.9) with zeta = 1: y(t) = r (1 - (1 + w t) e^{-w t}); forward Euler (4.14) is O(h)."""
    w, h, r = 0.5, 0.001, 5.0
    f = SecondOrderFilter(ReferenceModel(omega_rps=w, zeta=1.0))
    for n in range(int(10.0 / h)):
        y, yd, _ = f.step(r, h)
        t = n * h
        if n % 1000 == 0:
            assert y == pytest.approx(r * (1 - (1 + w * t) * math.exp(-w * t)), abs=2e-3)
            assert yd == pytest.approx(r * w * w * t * math.exp(-w * t), abs=2e-3)


def test_heading_reference_takes_the_short_way_round():
    f = SecondOrderFilter(ReferenceModel(omega_rps=0.3, zeta=1.0), y0=math.radians(170), angle=True)
    for _ in range(2000):
        f.step(math.radians(-170), 0.1)
    assert f.y == pytest.approx(math.radians(190), abs=1e-6)  # +20 deg, not -340 deg


def test_course_to_heading_removes_the_crab_angle():
    assert course_to_heading(0.5, 5.0, 0.0) == 0.5
    assert course_to_heading(0.0, 5.0, 5.0) == pytest.approx(-math.pi / 4)


def test_saturation_eq_4_7():
    assert saturate(0.3, 0.1) == 0.1 and saturate(-0.3, 0.1) == -0.1 and saturate(0.05, 0.1) == 0.05


def plant_forces(throttle: float, nozzle: float, u: float) -> tuple[float, float]:
    """The FMU's force model (3.11, 3.13-3.18) without rate limits: an independent oracle."""
    rpm = P.rpm_min + throttle * (P.rpm_max - P.rpm_min)
    delta = -P.nozzle_max_rad + nozzle * 2 * P.nozzle_max_rad
    t = P.thrust_per_jet(rpm, u)
    tau_u, tau_v = 2 * t * math.cos(delta), 2 * t * math.sin(delta)
    return tau_u, P.lever_x_m * tau_v


@pytest.mark.parametrize("tau_u, tau_r, u", [(3000.0, 0.0, 4.0), (4000.0, 1500.0, 5.0),
                                              (2500.0, -2000.0, 3.0), (6000.0, 800.0, 6.0)])
def test_allocation_inverts_the_plant_force_model(tau_u, tau_r, u):
    ap = Autopilot(Gains(), P, 0.1, 0.0, 0.0)
    throttle, nozzle, _, _, saturated = ap.allocate(tau_u, tau_r, u)
    assert not saturated
    got_u, got_r = plant_forces(throttle, nozzle, u)
    assert got_u == pytest.approx(tau_u, rel=1e-9)
    assert got_r == pytest.approx(tau_r, rel=1e-9, abs=1e-6)


def test_allocation_sign_positive_moment_needs_negative_nozzle():
    ap = Autopilot(Gains(), P, 0.1, 0.0, 0.0)
    _, nozzle, *_ = ap.allocate(3000.0, 1000.0, 5.0)
    assert nozzle < 0.5  # tau_r = l_x tau_v with l_x < 0
    _, nozzle, *_ = ap.allocate(3000.0, -1000.0, 5.0)
    assert nozzle > 0.5


def test_allocation_saturates_instead_of_exceeding_limits():
    ap = Autopilot(Gains(), P, 0.1, 0.0, 0.0)
    throttle, nozzle, _, delta, saturated = ap.allocate(100.0, 50000.0, 5.0)
    assert saturated and 0.0 <= nozzle <= 1.0 and abs(delta) == pytest.approx(P.nozzle_max_rad)
    throttle, *_ = ap.allocate(-5000.0, 0.0, 5.0)  # the jets cannot pull: idle
    assert throttle == 0.0


def test_heading_controller_turns_towards_the_reference_and_saturates():
    g = Gains()
    ap = Autopilot(g, P, 0.1, 5.0, 0.0)
    ap.heading_ref.y = math.radians(60)  # reference far to starboard
    for _ in range(3):  # the yaw-rate reference model lags the heading controller by design (4.9)
        out = ap.step(5.0, math.radians(60), 0.0, 5.0, 0.0, 0.0)
    assert out.yaw_rate_ref_rps > 0 and out.nozzle < 0.5  # starboard turn: negative nozzle angle
    for _ in range(100):
        out = ap.step(5.0, math.radians(60), 0.0, 5.0, 0.0, 0.0)
    assert out.yaw_rate_ref_rps == pytest.approx(g.yaw_rate_limit_rps, rel=1e-3)  # (4.7)


def test_surge_controller_feedforward_cancels_the_damping():
    """At u = u_d and steady reference, tau_u = -m F_u = drag (4.1a)."""
    ap = Autopilot(Gains(), P, 0.1, 5.0, 0.0)
    out = ap.step(5.0, 0.0, 0.0, 5.0, 0.0, 0.0)
    assert out.tau_u_n == pytest.approx(P.surge_drag(5.0), rel=1e-12)
    assert out.tau_r_nm == pytest.approx(0.0, abs=1e-9)


def test_integral_action_removes_a_steady_offset():
    """With a model error (a constant extra drag the controller does not know), (4.4a) with k_i > 0
    brings the steady surge error to zero, (4.1a) leaves an offset."""
    def simulate(k_i: float) -> float:
        ap = Autopilot(Gains(k_i_surge=k_i), P, 0.1, 5.0, 0.0)
        u = 5.0
        for _ in range(6000):
            out = ap.step(5.0, 0.0, 0.0, u, 0.0, 0.0)
            u_dot = (out.tau_u_n - P.surge_drag(u) - 300.0) / P.mass_kg
            u += 0.1 * u_dot
        return u
    assert abs(simulate(0.0) - 5.0) > 0.05
    assert simulate(0.05) == pytest.approx(5.0, abs=1e-3)


@pytest.mark.parametrize("zeta", [0.2, 0.7, 1.0, 1.5, 3.0])
def test_the_longest_stable_euler_step_of_a_reference_model_is_the_closed_form(zeta):
    """(4.14b) is x[n+1] = (I + h A) x[n]; with A's eigenvalues lambda it is stable while |1 + h lambda| < 1:
    h < 2 zeta / w for zeta < 1, h < 2 / (w (zeta + sqrt(zeta^2 - 1))) for zeta >= 1. The filter itself,
    stepped just inside and just outside that bound, settles or grows."""
    w = 1.7
    bound = 2 * zeta / w if zeta < 1 else 2 / (w * (zeta + math.sqrt(zeta * zeta - 1)))
    model = ReferenceModel(omega_rps=w, zeta=zeta)
    assert model.euler_radius(0.99 * bound) < 1.0 <= model.euler_radius(1.01 * bound)
    A = np.array([[0.0, 1.0], [-w * w, -2 * zeta * w]])
    for h in (0.5 * bound, 0.99 * bound, 1.01 * bound, 2.0 * bound):
        # (abs: at zeta = 1 the eigenvalue is double and numpy's is exact only to ~sqrt(machine epsilon))
        assert model.euler_radius(h) == pytest.approx(max(abs(np.linalg.eigvals(np.eye(2) + h * A))), abs=1e-6)
    for h, settles in ((0.97 * bound, True), (1.03 * bound, False)):
        f = SecondOrderFilter(model)
        for _ in range(20000):
            f.step(1.0, h)
        assert (abs(f.y - 1.0) < 1e-6) is settles


@pytest.mark.parametrize("zeta", [0.2, 1.0, 3.0])
def test_every_step_shorter_than_the_bound_is_stable(zeta):
    """Forward Euler is stable for every h below its bound, however small: at zeta = 1 (a double root) the
    radius from I + h A's own eigenvalues came out above 1 for h = 1e-9 and the scenario refused the step
    as unstable, "needs step_s < 8.4e-10"."""
    w = 2.0
    model = ReferenceModel(omega_rps=w, zeta=zeta)
    bound = 2 * zeta / w if zeta < 1 else 2 / (w * (zeta + math.sqrt(zeta * zeta - 1)))
    for h in [bound * 10.0 ** -e for e in range(1, 13)]:
        assert model.euler_radius(h) < 1.0, h
    assert stability.loop_radius(2.0, 0.5, 1e-9) < 1.0 and stability.loop_radius(2.0, 1.0, 1e-12) < 1.0
    # the loops' radius is I + h M's spectral radius (M = [[-k_p, -k_i], [1, 0]], distinct roots)
    for k_p, k_i, h in ((2.0, 0.5, 0.3), (0.5, 2.0, 0.7), (4.0, 0.1, 0.6)):
        M = np.array([[-k_p, -k_i], [1.0, 0.0]])
        assert stability.loop_radius(k_p, k_i, h) == pytest.approx(max(abs(np.linalg.eigvals(np.eye(2) + h * M))),
                                                                   rel=1e-12)


def test_a_tiny_step_is_not_refused_as_unstable():
    assert Gains().unstable_at(1e-9) == [] and Gains().unstable_at(1e-4) == []


@pytest.mark.parametrize("part, gains, bound", [
    ("controller.k_p_yaw_rate", {"k_p_yaw_rate": 2.0, "yaw_rate_ref": ReferenceModel(omega_rps=0.5)}, 1.0),
    ("controller.k_p_yaw_rate", {"k_p_yaw_rate": 4.0, "yaw_rate_ref": ReferenceModel(omega_rps=0.5)}, 0.5),
    ("controller.k_p_yaw_rate", {"k_p_yaw_rate": 8.0, "yaw_rate_ref": ReferenceModel(omega_rps=0.5)}, 0.25),
    ("controller.yaw_rate_ref", {"k_p_yaw_rate": 0.5, "yaw_rate_ref": ReferenceModel(omega_rps=4.0)}, 0.5),
])
def test_the_step_bounds_the_scenario_checks_are_where_the_loop_on_the_plant_stops_settling(base_fmu, part, gains,
                                                                                          bound):
    """A 30 deg heading step at 5 m/s on the plant FMU, the autopilot sampled every h. Each bound is
    necessary (one loop on its own), not sufficient (the loops are cascaded through a saturating nozzle):
    just outside it the yaw rate keeps oscillating (its growth held by the nozzle's saturation) and
    `Autopilot.unstable_at` (the scenario's check) names the loop; 10 % inside it the yaw rate settles
    to rounding noise within 200 s and the check passes."""
    fmu = UnzippedFmu.open(base_fmu)
    try:
        for h, stable in ((0.9 * bound, True), (1.03 * bound, False)):
            g = Gains(**gains)
            assert (g.unstable_at(h) == []) is stable
            assert stable or g.unstable_at(h)[0].startswith(part)
            ap = Autopilot(g, P, h, 5.0, 0.0)
            plant = open_plant(fmu, "x", {"surge_0": 5.0})
            try:
                o, rates = plant.output_dict(), []
                for _ in range(int(200 / h)):
                    out = ap.step(5.0, math.radians(30), o["heading"], o["surge"], o["sway"], o["yaw_rate"])
                    plant.step(out.throttle, out.nozzle, h)
                    o = plant.output_dict()
                    rates.append(o["yaw_rate"])
            finally:
                plant.close()
            last = rates[-int(30 / h):]
            swing = max(last) - min(last)
            assert (swing < 1e-8) is stable, (h, swing)  # the turn's 0.08 rad/s decayed by 1e-7, or not
    finally:
        fmu.close()
