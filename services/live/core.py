"""Live view core: an observer that hands every bus message and, once per step, the scene
(services.scene) to a live sink (services.live.server: the Foxglove WebSocket server). Outside the
lockstep barrier like the recorder, so a slow or absent viewer never holds the run; the sink decides
what a viewer gets (at most `output.live_rate_hz` per key of wall time) and drops the rest."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol

from foxglove.messages import SceneUpdate

from usvcosim.contracts import topics
from usvcosim.contracts.messages import ColavStatus, Message, ObstacleTracks, VesselState
from usvcosim.contracts.scenario import Scenario
from usvcosim.contracts.topology import colav_enabled, colav_for, primary_controller
from usvcosim.services.core import Core, Need, Outputs
from usvcosim.services.scene import SceneBuilder


class LiveSink(Protocol):
    def message(self, key: str, message: Message, payload: bytes | None) -> None: ...
    def scene_due(self) -> bool: ...
    def scene(self, update: SceneUpdate, sim_time_s: float) -> None: ...
    def close(self) -> None: ...


class LiveCore(Core):
    kind = "live"
    observer = True

    def __init__(self, scenario: Scenario, run_id: str, sink: LiveSink, instance: str = "live"):
        super().__init__(instance, run_id, scenario)
        self.sink = sink
        self.builder = SceneBuilder(scenario)
        self._state_keys = [topics.state(run_id, v.name) for v in scenario.vessels]
        self._truth_key = topics.tracks(run_id, ground_truth=True) if scenario.obstacles else None
        self._colav_key = (topics.colav(run_id, colav_for(scenario, primary_controller(scenario)))
                           if colav_enabled(scenario) else None)
        self._keys = [*self._state_keys, *(k for k in (self._truth_key, self._colav_key) if k)]

    def subscriptions(self) -> list[str]:
        return [topics.all_pattern(self.run_id)]

    def needs(self, k: int) -> list[Need]:
        return [Need(key, k) for key in self._keys]

    def observe(self, key: str, message: Message, payload: bytes | None) -> None:
        self.sink.message(key, message, payload)

    def step(self, k: int, inputs: Mapping[str, Message | None]) -> Outputs:
        self.steps += 1
        if self.sink.scene_due():
            states = [s if isinstance(s := inputs.get(key), VesselState) else None for key in self._state_keys]
            truth = inputs.get(self._truth_key) if self._truth_key else None
            colav = inputs.get(self._colav_key) if self._colav_key else None
            t = round(k * self.step_s, 9)
            self.sink.scene(self.builder.build(t, states, truth.tracks if isinstance(truth, ObstacleTracks) else [],
                                               colav if isinstance(colav, ColavStatus) else None), t)
        return []


    def finish(self, completed_steps: int | None = None) -> None:
        self.sink.close()
