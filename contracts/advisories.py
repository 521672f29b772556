"""What a valid scenario asks that the vessels cannot do well: warnings `validate` and `run` print
before the run, which goes ahead and shows it (an experiment on the vessels' limits is a valid one)."""

from __future__ import annotations

import math

from usvcosim.contracts.scenario import Scenario


def advisories(scenario: Scenario) -> list[str]:
    """What a valid scenario asks that the formation cannot do well (the run goes ahead and shows it):
    a duration that is no whole number of steps; a live view of a lockstep run; an obstacle's manoeuvre
    after the run's end; obstacles without a mission (nothing avoids them); with a mission, vessels
    starting in another order across the first leg than the formation's (scenario order, port to
    starboard), whom the formation task then swaps across, through each other's way; and, for the
    built-in Odin/Frigg, a mission speed outside the surge the jets hold between idle and full shaft
    speed, or one that a turn of R_c asks of the vessel on its inside (U (R_c - d_f) / R_c) or outside."""
    out = _duration_advisories(scenario)
    end = scenario.simulation.end_s
    out += [f"obstacles[{i}].manoeuvres[{j}].at_s = {m.at_s:g} is after the run's end ({round(end, 9):g} s): "
            "it never happens" for i, o in enumerate(scenario.obstacles) for j, m in enumerate(o.manoeuvres)
            if m.at_s >= end]
    if scenario.output.live and scenario.simulation.mode == "lockstep":
        out.append("output.live: a lockstep run does not wait for a viewer (it runs as fast as it can, and the "
                   f"view gets at most output.live_rate_hz = {scenario.output.live_rate_hz:g} frames a second of "
                   "wall time): --mode realtime to watch it at its own pace")
    m = scenario.mission
    if m is None:
        return out + (["obstacles: without a [mission] no COLAV service runs (COLAV steers the formation's path): "
                       "the vessels follow their plans, the obstacles only move and their clearance is measured"
                       ] if scenario.obstacles else [])
    names = ", ".join(v.name for v in scenario.vessels)
    (n0, e0), (n1, e1) = m.waypoints[0], m.waypoints[1]
    gamma = math.atan2(e1 - e0, n1 - n0)
    across = [-math.sin(gamma) * (v.north_m - n0) + math.cos(gamma) * (v.east_m - e0) for v in scenario.vessels]
    if any(abs(b - a) < 1e-9 for a, b in zip(across, across[1:], strict=False)):
        out.append("vessels: some start in line along the first leg (the same offset across it): the formation "
                   f"puts them port to starboard in scenario order ({names}) "
                   "and will move them across to get there")
    elif any(b < a for a, b in zip(across, across[1:], strict=False)):
        order = ", ".join(v.name for _, v in sorted(zip(across, scenario.vessels, strict=True), key=lambda x: x[0]))
        out.append(f"vessels: the formation puts them port to starboard in scenario order "
                   f"({names}), they start across the first leg as "
                   f"{order}: it will swap them, and they may collide doing it")
    if scenario.plant.builtin:  # Odin and Frigg (another FMU: another boat's limits)
        out += _speed_advisories(scenario, m.speed_mps)
    return out


def _duration_advisories(scenario: Scenario) -> list[str]:
    """A duration that is no whole number of steps runs the nearest whole number (more or less time)."""
    sim = scenario.simulation
    ran = sim.end_s
    if abs(ran - sim.duration_s) <= 1e-9 * max(1.0, sim.duration_s):
        return []
    return [f"simulation.duration_s = {sim.duration_s:g} is no whole number of steps of {sim.step_s:g} s: the run "
            f"takes {sim.steps} steps, {round(ran, 9):g} s"]


def _speed_advisories(scenario: Scenario, u: float) -> list[str]:
    from usvcosim.contracts.vessel import ODIN_FRIGG

    slowest, fastest = ODIN_FRIGG.steady_surge(ODIN_FRIGG.rpm_min), ODIN_FRIGG.steady_surge(ODIN_FRIGG.rpm_max)
    r, d = scenario.trajectory.inscribed_radius_m, scenario.formation.cross_track_offset_m
    jets = f"the jets hold {slowest:.2f}-{fastest:.2f} m/s (eqs. 3.13, 3.9a)"
    if not slowest <= u <= fastest:
        return [f"mission.speed_mps = {u}: {jets}; the vessels will not sail the speed asked for"]
    inside, outside = u * (r - d) / r, u * (r + d) / r
    if inside < slowest or outside > fastest:
        which, need = ("inside", inside) if inside < slowest else ("outside", outside)
        return [f"mission.speed_mps = {u}: on a turn of trajectory.inscribed_radius_m = {r} the vessel on the "
                f"{which}, formation.cross_track_offset_m = {d} off the path, would sail {need:.2f} m/s, and {jets}: "
                "the formation may open up in turns"]
    return []
