"""Controller core for one vessel: set-point plan -> autopilot (thesis ch. 4) -> jet demands.

Step k reads the vessel's own `state` stamped k and publishes the `command` stamped k, which the
plant holds over [t_k, t_k+1) (zero-order hold, no extra delay in lockstep).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from contracts import topics
from contracts.messages import ActuatorCommand, AutopilotTelemetry, Message, VesselState
from contracts.scenario import Scenario, SetPoint
from contracts.vessel import ODIN_FRIGG
from services.controller.autopilot import Autopilot
from services.runtime.core import Core, Need


class Plan:
    """Piecewise-constant heading / speed set-points from the scenario."""

    def __init__(self, points: list[SetPoint], initial_heading_deg: float, initial_speed_mps: float):
        self.points = points or [SetPoint(at_s=0.0, heading_deg=initial_heading_deg,
                                          speed_mps=initial_speed_mps)]
        self.initial = (initial_speed_mps, math.radians(initial_heading_deg))

    def at(self, t: float) -> tuple[float, float]:
        """(speed m/s, heading rad) in force at time t."""
        active = None
        for p in self.points:
            if p.at_s <= t + 1e-9:
                active = p
        if active is None:
            return self.initial
        return active.speed_mps, math.radians(active.heading_deg)


class ControllerCore(Core):
    kind = "controller"

    def __init__(self, scenario: Scenario, run_id: str, vessel: str):
        super().__init__(f"controller@{vessel}", run_id, scenario.simulation.step_s)
        spec = next(v for v in scenario.vessels if v.name == vessel)
        self.vessel = vessel
        self.plan = Plan(spec.plan, spec.heading_deg, spec.surge_mps)
        self.autopilot = Autopilot(scenario.controller, ODIN_FRIGG, self.step_s, spec.surge_mps,
                                   math.radians(spec.heading_deg))
        self._state_key = topics.state(run_id, vessel)
        self._command_key = topics.command(run_id, vessel)

    def subscriptions(self) -> list[str]:
        return [self._state_key]

    def publications(self) -> list[str]:
        return [self._command_key]

    def needs(self, k: int) -> list[Need]:
        return [Need(self._state_key, k)]

    def step(self, k: int, inputs: Mapping[str, Message | None]) -> list[tuple[str, Message]]:
        state = inputs.get(self._state_key)
        if not isinstance(state, VesselState):
            return []  # realtime, before the first state arrived: nothing to act on
        speed, heading = self.plan.at(k * self.step_s)
        out = self.autopilot.step(speed, heading, state.heading_rad, state.surge_mps, state.sway_mps,
                                  state.yaw_rate_rps)
        telemetry = AutopilotTelemetry(
            surge_setpoint_mps=speed, surge_ref_mps=out.surge_ref_mps, heading_setpoint_rad=heading,
            heading_ref_rad=out.heading_ref_rad, yaw_rate_ref_rps=out.yaw_rate_ref_rps,
            tau_u_n=out.tau_u_n, tau_r_nm=out.tau_r_nm)
        self.counters.steps += 1
        return [(self._command_key, ActuatorCommand(
            header=self.header(self._command_key, self.stamp(k)), vessel=self.vessel,
            throttle=out.throttle, nozzle=out.nozzle, autopilot=telemetry))]
