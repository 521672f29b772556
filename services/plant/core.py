"""Plant core: one FMU instance per vessel; step k applies command u_k over [t_k, t_k+1).

Reads `command` stamped k for every vessel, publishes `state` stamped k+1. The initial state
(stamp 0) comes from the scenario's initial conditions through the FMU's *_0 parameters.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from usvcosim.contracts import topics
from usvcosim.contracts.messages import ActuatorCommand, Message, VesselState
from usvcosim.contracts.scenario import Scenario
from usvcosim.contracts.vessel import ODIN_FRIGG
from usvcosim.services.core import Core, Need, Outputs
from usvcosim.services.plant.fmu import PlantFmu, UnzippedFmu, initial_parameters, open_plant

#: FMU output -> VesselState field, for the optional outputs a plant may offer.
OPTIONAL_FIELDS = {"rpm": "rpm", "nozzle_angle": "nozzle_angle_rad", "thrust": "thrust_n",
                   "tau_u": "tau_u_n", "tau_v": "tau_v_n", "tau_r": "tau_r_nm"}

NEUTRAL_COMMAND = (0.0, 0.5)  # idle throttle, centred nozzle: used before the first command (realtime)


class PlantCore(Core):
    kind = "plant"
    messages = (VesselState,)
    stamp_offset = 1  # step k integrates over [t_k, t_k+1): the state it publishes is stamped k+1

    def __init__(self, scenario: Scenario, run_id: str, fmu_path: str, instance: str = "plant",
                 vessel: str | None = None):
        """vessel=None: one plant for every vessel; else this vessel's FMU instance only."""
        super().__init__(instance, run_id, scenario)
        specs = [v for v in scenario.vessels if vessel is None or v.name == vessel]
        self.vessels = [v.name for v in specs]
        self.fmu = UnzippedFmu.open(fmu_path)
        self.fmi_version = self.fmu.info.fmi_version
        self.instances: dict[str, PlantFmu] = {}
        # a vessel that starts at speed starts with its jets at the trim shaft speed, not idling (a
        # plant that offers rpm_0 and is not given one by the scenario)
        has_rpm_0 = any(mv.name == "rpm_0" and mv.causality == "parameter"
                        for mv in self.fmu.model_description.modelVariables)
        try:
            for v in specs:
                extra = dict(scenario.plant.parameters)
                if has_rpm_0 and "rpm_0" not in extra:
                    extra["rpm_0"] = ODIN_FRIGG.trim_rpm(v.surge_mps)
                params = initial_parameters(v.north_m, v.east_m, math.radians(v.heading_deg), v.surge_mps,
                                            extra=extra)
                self.instances[v.name] = open_plant(self.fmu, v.name, params)
        except Exception:
            self.finish()
            raise
        self._state_keys = {v: topics.state(run_id, v) for v in self.vessels}
        self._command_keys = {v: topics.command(run_id, v) for v in self.vessels}
        self._last_command = {v: NEUTRAL_COMMAND for v in self.vessels}
        names = self.instances[self.vessels[0]].output_names
        self._optional = [(i, OPTIONAL_FIELDS[n]) for i, n in enumerate(names) if n in OPTIONAL_FIELDS]

    @classmethod
    def keys_published(cls, scenario: Scenario, run_id: str, vessel: str | None) -> list[str]:
        return [topics.state(run_id, v.name) for v in scenario.vessels if vessel is None or v.name == vessel]

    def subscriptions(self) -> list[str]:
        return list(self._command_keys.values())

    def needs(self, k: int) -> list[Need]:
        return [Need(key, k) for key in self._command_keys.values()]

    def _state(self, vessel: str, stamp: int, applied: tuple[float, float] | None) -> tuple[str, Message]:
        out = self.instances[vessel].outputs
        key = self._state_keys[vessel]
        extra = {f: out[i] for i, f in self._optional}
        if applied is not None:  # what the vessel's motion since the last state comes from
            extra["applied_throttle"], extra["applied_nozzle"] = applied
        return key, VesselState(header=self.header(key, stamp), vessel=vessel, north_m=out[0],
                                east_m=out[1], heading_rad=out[2], surge_mps=out[3], sway_mps=out[4],
                                yaw_rate_rps=out[5], **extra)

    def initial_outputs(self) -> Outputs:
        return [self._state(v, 0, None) for v in self.vessels]

    def step(self, k: int, inputs: Mapping[str, Message | None]) -> Outputs:
        outputs = []
        for v in self.vessels:
            cmd = inputs.get(self._command_keys[v])
            if isinstance(cmd, ActuatorCommand):
                self._last_command[v] = (cmd.throttle, cmd.nozzle)
            throttle, nozzle = self._last_command[v]
            self.instances[v].step(throttle, nozzle, self.step_s)
            outputs.append(self._state(v, self.stamp(k), (throttle, nozzle)))
        self.steps += 1
        return outputs

    def finish(self, completed_steps: int | None = None) -> None:
        for inst in self.instances.values():
            inst.close()
        self.instances = {}
        self.fmu.close()
