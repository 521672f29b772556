"""Physics of the plant FMUs against thesis ch. 3 and independent oracles (contracts.vessel)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import open_plant

from usvcosim.contracts.vessel import ODIN_FRIGG as P
from usvcosim.fmus.instance import FmuError, UnzippedFmu

THROTTLE_1096 = (1096.0 - P.rpm_min) / (P.rpm_max - P.rpm_min)


def run(path, inputs, h=0.1, **params):
    """One instance over a list of (throttle, nozzle) demands; the outputs before and after each step."""
    fmu = UnzippedFmu.open(path)
    plant = open_plant(fmu, "sim", params)
    try:
        rows = [plant.output_dict()]
        for throttle, nozzle in inputs:
            plant.step(throttle, nozzle, h)
            rows.append(plant.output_dict())
        return rows
    finally:
        plant.close()
        fmu.close()


def col(rows, name):
    return np.array([r[name] for r in rows])


def test_steady_surge_at_1096_rpm_is_10_knots(base_fmu):
    rows = run(base_fmu, [(THROTTLE_1096, 0.5)] * 3000)
    assert rows[-1]["rpm"] == pytest.approx(1096.0)
    assert rows[-1]["surge"] == pytest.approx(5.14, rel=0.02)
    # independent oracle: 2T(1096, u) = drag(u) from eqs. 3.9a, 3.13, 3.17a, solved in Python
    assert rows[-1]["surge"] == pytest.approx(P.steady_surge(1096.0), abs=1e-6)


@pytest.mark.parametrize("throttle, rpm", [(0.0, P.rpm_min), (1.0, P.rpm_max)])
def test_the_slowest_and_fastest_steady_surge_are_the_jets_at_idle_and_full(base_fmu, throttle, rpm):
    """The speed range the scenario's advisories quote (contracts.advisories): at idle the
    jets still push the hull at ~1.27 m/s, at full shaft speed ~9.2 m/s."""
    rows = run(base_fmu, [(throttle, 0.5)] * 6000, surge_0=5.0)
    assert rows[-1]["rpm"] == pytest.approx(rpm)
    assert rows[-1]["surge"] == pytest.approx(P.steady_surge(rpm), abs=1e-6)


def test_forces_follow_eqs_3_13_to_3_18(base_fmu):
    rows = run(base_fmu, [(0.7, 0.8)] * 50)
    for r in rows[1:]:
        t = P.thrust_per_jet(r["rpm"], r["surge"])  # no current: water-relative = over ground
        assert r["thrust"] == pytest.approx(t, rel=1e-12)
        assert r["tau_u"] == pytest.approx(2 * t * math.cos(r["nozzle_angle"]), rel=1e-12)
        assert r["tau_v"] == pytest.approx(2 * t * math.sin(r["nozzle_angle"]), rel=1e-12)
        assert r["tau_r"] == pytest.approx(P.lever_x_m * r["tau_v"], rel=1e-12)


def test_thrust_rises_with_rpm_and_falls_mildly_with_speed():
    rpms = np.linspace(P.rpm_min, P.rpm_max, 50)
    thrust = [P.thrust_per_jet(w, 5.0) for w in rpms]
    assert all(b > a > 0 for a, b in zip(thrust, thrust[1:], strict=False))
    speeds = np.linspace(0.0, 10.0, 50)
    by_speed = [P.thrust_per_jet(1096.0, u) for u in speeds]
    assert all(b < a for a, b in zip(by_speed, by_speed[1:], strict=False))
    assert by_speed[-1] / by_speed[0] > 0.7  # mild: < 30 % loss from rest to ~20 kn


def test_centred_nozzle_keeps_heading(base_fmu):
    rows = run(base_fmu, [(0.6, 0.5)] * 600, heading_0=1.0)
    assert np.all(col(rows, "heading") == 1.0)
    assert np.all(col(rows, "yaw_rate") == 0.0)
    track = np.arctan2(col(rows, "east")[-1], col(rows, "north")[-1])
    assert track == pytest.approx(1.0, abs=1e-12)


def test_positive_nozzle_turns_to_port(base_fmu):
    """Sign convention the controller's allocation relies on: nozzle > 0.5 -> delta > 0 ->
    tau_v > 0, tau_r = l_x tau_v < 0 (l_x = -3.82 m) -> negative yaw rate, heading decreasing."""
    rows = run(base_fmu, [(0.5, 0.7)] * 300, surge_0=5.0, rpm_0=1096.0)
    assert rows[-1]["nozzle_angle"] > 0
    assert rows[-1]["tau_r"] < 0
    assert rows[-1]["yaw_rate"] < 0
    assert rows[50]["heading"] < 0


def test_plus_minus_nozzle_give_mirror_image_turning_circles(base_fmu):
    a = run(base_fmu, [(0.5, 0.8)] * 1200, surge_0=5.0)
    b = run(base_fmu, [(0.5, 0.2)] * 1200, surge_0=5.0)
    np.testing.assert_allclose(col(a, "north"), col(b, "north"), rtol=0, atol=1e-9)
    np.testing.assert_allclose(col(a, "east"), -col(b, "east"), rtol=0, atol=1e-9)
    np.testing.assert_allclose(col(a, "yaw_rate"), -col(b, "yaw_rate"), rtol=0, atol=1e-12)
    # steady turn: the path is a circle of radius U / |r|
    u, v, r = a[-1]["surge"], a[-1]["sway"], a[-1]["yaw_rate"]
    radius = math.hypot(u, v) / abs(r)
    pts = np.c_[col(a, "north")[-300:], col(a, "east")[-300:]]
    centre = pts.mean(axis=0)  # 30 s of a ~steady circle: use a least-squares centre instead
    A = np.c_[2 * pts, np.ones(len(pts))]
    sol, *_ = np.linalg.lstsq(A, (pts**2).sum(axis=1), rcond=None)
    centre = sol[:2]
    fitted = math.sqrt(sol[2] + centre @ centre)
    assert fitted == pytest.approx(radius, rel=1e-3)


def test_throttle_zero_coasts_down_monotonically(base_fmu):
    rows = run(base_fmu, [(0.0, 0.5)] * 1200, surge_0=5.5, rpm_0=1096.0)
    surge = col(rows, "surge")
    assert np.all(np.diff(surge) <= 0)
    assert surge[-1] < 2.0
    assert surge[-1] > 0  # idle RPM still gives a little thrust: no reversing (Assumption 3.3)


def test_rate_limits_hold(base_fmu):
    h = 0.1
    rows = run(base_fmu, [(1.0, 1.0)] * 50 + [(0.0, 0.0)] * 80, h=h)
    rpm, delta = col(rows, "rpm"), col(rows, "nozzle_angle")
    assert np.max(np.abs(np.diff(rpm))) == pytest.approx(P.rpm_rate_per_s * h, rel=1e-9)
    assert np.max(np.abs(np.diff(delta))) == pytest.approx(P.nozzle_rate_rps * h, rel=1e-9)
    assert rpm.max() == pytest.approx(P.rpm_max) and rpm[-1] == pytest.approx(P.rpm_min)
    assert delta.max() == pytest.approx(P.nozzle_max_rad) and delta[-1] == pytest.approx(-P.nozzle_max_rad)


def test_out_of_range_demands_saturate(base_fmu):
    over = run(base_fmu, [(2.5, 7.0)] * 100)
    top = run(base_fmu, [(1.0, 1.0)] * 100)
    assert over == top
    under = run(base_fmu, [(-3.0, -1.0)] * 100)
    bottom = run(base_fmu, [(0.0, 0.0)] * 100)
    assert under == bottom


def _random_inputs(n, seed=1, hold=10):
    rng = np.random.default_rng(seed)
    demands = rng.uniform(0, 1, size=(n // hold + 1, 2))
    return [tuple(demands[i // hold]) for i in range(n)]


def test_fmi2_and_fmi3_builds_give_identical_trajectories(fmu_paths):
    inputs = _random_inputs(600)
    for name in ("odin-frigg-3dof", "odin-frigg-3dof-current"):
        extra = {"current_speed": 0.7, "current_direction": 2.0} if "current" in name else {}
        a = run(fmu_paths[(name, 2)], inputs, surge_0=3.0, **extra)
        b = run(fmu_paths[(name, 3)], inputs, surge_0=3.0, **extra)
        assert a == b


def test_communication_step_0_01_and_0_1_agree(base_fmu):
    coarse_inputs = _random_inputs(300)
    coarse = run(base_fmu, coarse_inputs, h=0.1)
    fine = run(base_fmu, [u for u in coarse_inputs for _ in range(10)], h=0.01)[::10]
    # the same internal steps are taken either way: equal to rounding of the time bookkeeping
    for a, b in zip(coarse, fine, strict=True):
        for k in ("north", "east", "heading", "surge", "sway", "yaw_rate"):
            assert a[k] == pytest.approx(b[k], rel=1e-12, abs=1e-9)


def test_step_that_is_not_a_multiple_of_the_internal_step(base_fmu):
    """h = 0.03 is three whole internal steps: identical to h = 0.01. h = 0.015 is one internal step
    plus a 0.005 s remainder: the rate-limited actuators then move on a different grid, a first-order
    effect; stated tolerance over 15 s of a full-rudder turn: 2 cm, 1e-3 rad, 1 cm/s."""
    ref = run(base_fmu, [(0.8, 0.65)] * 1500, h=0.01)[::3]
    whole = run(base_fmu, [(0.8, 0.65)] * 500, h=0.03)
    split = run(base_fmu, [(0.8, 0.65)] * 1000, h=0.015)[::2]
    for r, a, b in zip(ref, whole, split, strict=True):
        for k, tol in (("north", 0.02), ("east", 0.02), ("heading", 1e-3), ("surge", 0.01)):
            assert a[k] == pytest.approx(r[k], rel=1e-12, abs=1e-9)
            assert b[k] == pytest.approx(r[k], abs=tol)
    assert split[-1]["north"] != ref[-1]["north"]  # the remainder step really ran


def test_two_instances_in_one_process_are_independent(base_fmu):
    fmu = UnzippedFmu.open(base_fmu)
    try:
        odin = open_plant(fmu, "odin", {"east_0": -20.0})
        frigg = open_plant(fmu, "frigg", {"east_0": 20.0, "heading_0": 0.3})
        for _ in range(200):
            odin.step(0.6, 0.7, 0.1)
            frigg.step(0.3, 0.4, 0.1)
        together = (odin.output_dict(), frigg.output_dict())
        odin.close()
        frigg.close()
    finally:
        fmu.close()
    alone_odin = run(base_fmu, [(0.6, 0.7)] * 200, east_0=-20.0)[-1]
    alone_frigg = run(base_fmu, [(0.3, 0.4)] * 200, east_0=20.0, heading_0=0.3)[-1]
    assert together == (alone_odin, alone_frigg)


def test_reinstantiation_reproduces_the_run(fmu_paths):
    for v in (2, 3):
        path = fmu_paths[("odin-frigg-3dof", v)]
        assert run(path, [(0.7, 0.6)] * 100) == run(path, [(0.7, 0.6)] * 100)


@pytest.mark.parametrize("version", [2, 3])
def test_nan_input_and_bad_step_are_errors_not_crashes(fmu_paths, version):
    fmu = UnzippedFmu.open(fmu_paths[("odin-frigg-3dof", version)])
    plant = open_plant(fmu, "bad", {})
    try:
        with pytest.raises(FmuError, match="non-finite value nan for throttle"):
            plant.step(float("nan"), 0.5, 0.1)
        with pytest.raises(FmuError, match="non-finite value inf for nozzle"):
            plant.step(0.5, float("inf"), 0.1)
        with pytest.raises(FmuError, match="step size must be > 0"):
            plant.step(0.5, 0.5, 0.0)
        with pytest.raises(FmuError, match="step size must be > 0"):
            plant.step(0.5, 0.5, -0.1)
    finally:
        plant.close()
        fmu.close()


def test_invalid_parameter_fails_initialisation(base_fmu):
    fmu = UnzippedFmu.open(base_fmu)
    try:
        with pytest.raises(FmuError, match="internal_step must be in"):
            open_plant(fmu, "x", {"internal_step": 0.05})
        with pytest.raises(FmuError, match="no such FMU variable"):
            open_plant(fmu, "x", {"warp_drive": 1.0})
    finally:
        fmu.close()


def test_current_variant_equals_base_plant_at_zero_current(base_fmu, current_fmu):
    inputs = _random_inputs(800, seed=3)
    a = run(base_fmu, inputs, surge_0=4.0, heading_0=0.5)
    b = run(current_fmu, inputs, surge_0=4.0, heading_0=0.5)
    for ra, rb in zip(a, b, strict=True):
        for k, val in ra.items():
            assert rb[k] == val, k


def test_current_variant_drifts_with_the_current_when_the_jets_idle(current_fmu):
    # jets stopped entirely (rpm_min = 0 => alpha(0) = b0 < 0 => no thrust), vessel at rest in the water
    rows = run(current_fmu, [(0.0, 0.5)] * 600, rpm_min=0.0, rpm_0=0.0, current_speed=1.0,
               current_direction=math.pi / 2, heading_0=0.0, sway_0=1.0)
    assert rows[-1]["thrust"] == 0.0
    # over ground the hull moves with the water: east at 1 m/s, body sway = +1 m/s, no surge
    assert rows[-1]["east"] == pytest.approx(60.0, abs=1e-9)
    assert rows[-1]["north"] == pytest.approx(0.0, abs=1e-9)
    assert rows[-1]["sway"] == pytest.approx(1.0) and rows[-1]["sway_rel"] == pytest.approx(0.0)
    # starting at rest over ground, the water-relative sway of -1 m/s decays and the hull picks up
    # the current: east speed rises monotonically towards 1 m/s
    rows = run(current_fmu, [(0.0, 0.5)] * 1200, rpm_min=0.0, rpm_0=0.0, current_speed=1.0,
               current_direction=math.pi / 2)
    east = col(rows, "east")
    speed = np.diff(east) / 0.1
    assert np.all(np.diff(speed) >= -1e-12) and speed[-1] > 0.9


def test_current_shifts_the_equilibrium_speed_over_ground(current_fmu):
    head = run(current_fmu, [(THROTTLE_1096, 0.5)] * 3000, current_speed=0.5, current_direction=math.pi)
    assert head[-1]["surge_rel"] == pytest.approx(5.1444, abs=1e-3)  # thrust & damping see the water
    assert head[-1]["surge"] == pytest.approx(head[-1]["surge_rel"] - 0.5, abs=1e-9)


def test_added_mass_slows_the_response_but_not_the_equilibrium(current_fmu):
    plain = run(current_fmu, [(THROTTLE_1096, 0.5)] * 3000)
    heavy = run(current_fmu, [(THROTTLE_1096, 0.5)] * 3000, X_udot=-500.0, Y_vdot=-2500.0, N_rdot=-8000.0)
    assert heavy[100]["surge"] < plain[100]["surge"]
    assert heavy[-1]["surge"] == pytest.approx(plain[-1]["surge"], rel=1e-6)
