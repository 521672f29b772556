"""Plant core: one plant instance per vessel (an FMU, or an SSP of several stepped by fmus.system); step k
applies the command u_k over [t_k, t_k+1).

Reads, for every vessel, its `command` (ActuatorCommand: an actuator-level plant) or its `reference`
(ReferenceCommand: a plant with its own low-level control) stamped k, and publishes `state` stamped k+1.
The initial state (stamp 0) comes from the scenario's initial conditions through the plant's `*_0`
bindings; each signal crosses the plant interface with its conversion (fmus.plant).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from usvcosim.contracts import topics
from usvcosim.contracts.messages import ActuatorCommand, Message, ReferenceCommand, VesselState
from usvcosim.contracts.plant import PlantFmuInfo
from usvcosim.contracts.scenario import Scenario
from usvcosim.contracts.topology import command_key
from usvcosim.contracts.vessel import ODIN_FRIGG
from usvcosim.fmus.plant import PlantFile, VesselPlant, describe_plant
from usvcosim.services.core import Core, Need, Outputs

#: interface signal -> VesselState field, for the optional outputs a plant may offer.
OPTIONAL_FIELDS = {"rpm": "rpm", "nozzle_angle": "nozzle_angle_rad", "thrust": "thrust_n",
                   "tau_u": "tau_u_n", "tau_v": "tau_v_n", "tau_r": "tau_r_nm"}


class PlantCore(Core):
    kind = "plant"
    messages = (VesselState,)
    stamp_offset = 1  # step k integrates over [t_k, t_k+1): the state it publishes is stamped k+1

    def __init__(self, scenario: Scenario, run_id: str, plant_files: Mapping[str, str], instance: str = "plant",
                 vessel: str | None = None):
        """`plant_files`: each vessel's plant file (its path); vessel=None: one plant for every vessel, else
        this vessel's instance only."""
        super().__init__(instance, run_id, scenario)
        specs = [v for v in scenario.vessels if vessel is None or v.name == vessel]
        self.vessels = [v.name for v in specs]
        self.files: dict[str, PlantFile] = {}
        self.instances: dict[str, VesselPlant] = {}
        self.infos: dict[str, PlantFmuInfo] = {}
        try:
            for v in specs:
                settings = scenario.plant_of(v.name)
                path = plant_files[v.name]
                if path not in self.files:
                    self.files[path] = PlantFile.open(path)
                file = self.files[path]
                info = self.infos[v.name] = describe_plant(path, settings, self._key(scenario, v.name))
                extra = dict(settings.parameters)
                # a vessel that starts at speed starts with its jets at the trim shaft speed, not idling (a plant
                # that offers rpm_0 and is not given one by the scenario)
                if file.has("rpm_0") and "rpm_0" not in extra:
                    extra["rpm_0"] = ODIN_FRIGG.trim_rpm(v.surge_mps)
                initial = (v.north_m, v.east_m, math.radians(v.heading_deg), v.surge_mps, 0.0, 0.0)
                self.instances[v.name] = VesselPlant(file, v.name, settings, info, initial, extra)
        except Exception:
            self.finish()
            raise
        self.fmi_version = next(iter(self.infos.values())).fmi_version
        self._state_keys = {v: topics.state(run_id, v) for v in self.vessels}
        self._command_keys = {v: command_key(scenario, run_id, v) for v in self.vessels}

    @staticmethod
    def _key(scenario: Scenario, vessel: str) -> str:
        i = next(i for i, v in enumerate(scenario.vessels) if v.name == vessel)
        return f"vessels[{i}].plant" if scenario.vessels[i].plant is not None else "plant"

    @classmethod
    def keys_published(cls, scenario: Scenario, run_id: str, vessel: str | None) -> list[str]:
        return [topics.state(run_id, v.name) for v in scenario.vessels if vessel is None or v.name == vessel]

    def subscriptions(self) -> list[str]:
        return list(self._command_keys.values())

    def needs(self, k: int) -> list[Need]:
        return [Need(key, k) for key in self._command_keys.values()]

    def _state(self, vessel: str, stamp: int, applied: list[float] | None) -> tuple[str, Message]:
        plant = self.instances[vessel]
        values = plant.values()
        key = self._state_keys[vessel]
        extra = {OPTIONAL_FIELDS[n]: values[6 + i] for i, n in enumerate(plant.optional_signals)}
        if applied is not None and plant.level == "actuator":  # what the motion since the last state comes from
            extra["applied_throttle"], extra["applied_nozzle"] = applied
        return key, VesselState(header=self.header(key, stamp), vessel=vessel, north_m=values[0],
                                east_m=values[1], heading_rad=values[2], surge_mps=values[3], sway_mps=values[4],
                                yaw_rate_rps=values[5], **extra)

    def initial_outputs(self) -> Outputs:
        return [self._state(v, 0, None) for v in self.vessels]

    def step(self, k: int, inputs: Mapping[str, Message | None]) -> Outputs:
        outputs = []
        for v in self.vessels:
            plant = self.instances[v]
            cmd = inputs.get(self._command_keys[v])
            if isinstance(cmd, ActuatorCommand):
                plant.commands[0], plant.commands[1] = cmd.throttle, cmd.nozzle
            elif isinstance(cmd, ReferenceCommand):
                refs = {"surge_ref": cmd.surge_mps, "heading_ref": cmd.heading_rad, "yaw_rate_ref": cmd.yaw_rate_rps}
                for i, name in enumerate(plant.input_signals):
                    plant.commands[i] = refs[name]
            plant.step(self.step_s)
            outputs.append(self._state(v, self.stamp(k), plant.commands))
        self.steps += 1
        return outputs

    def finish(self, completed_steps: int | None = None) -> None:
        for inst in self.instances.values():
            inst.close()
        self.instances = {}
        for f in self.files.values():
            f.close()
        self.files = {}
