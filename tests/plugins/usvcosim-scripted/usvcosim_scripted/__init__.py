"""A scripted COLAV method: from each listed time on, the guidance course turned by an offset at a factor of
the mission speed (what an agent's actions are, replayed), held until the next. `colav.method = "scripted"`:

    [colav.methods.scripted]
    actions = [[0.0, 0.0, 1.0], [60.0, 30.0, 0.8], [140.0, 0.0, 1.0]]   # [t_s, offset_deg, speed_factor]
"""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict, Field, field_validator

from usvcosim.contracts.scenario import Scenario
from usvcosim.services.algorithms.colav_method import ColavDecision, ColavInput, ColavMethod, offset_decision


class ScriptedParameters(BaseModel):
    model_config = ConfigDict(extra="forbid")
    actions: list[tuple[float, float, float]] = Field(min_length=1)

    @field_validator("actions")
    @classmethod
    def _in_order(cls, v: list[tuple[float, float, float]]) -> list[tuple[float, float, float]]:
        if [a[0] for a in v] != sorted(a[0] for a in v):
            raise ValueError("actions must be in increasing time order")
        if any(not 0.0 < a[2] <= 1.0 for a in v):
            raise ValueError("a speed factor is in (0, 1]")
        return v


class Scripted(ColavMethod):
    name = "scripted"
    Parameters = ScriptedParameters

    def __init__(self, parameters: BaseModel, scenario: Scenario):
        super().__init__(parameters, scenario)
        assert isinstance(parameters, ScriptedParameters)
        self.actions = list(parameters.actions)
        self.index = -1
        self.held = ColavDecision()

    def decide(self, view: ColavInput) -> ColavDecision:
        due = max((i for i, a in enumerate(self.actions) if a[0] <= view.t_s + 1e-9), default=-1)
        if due != self.index:  # a new action: its course from the guidance course now, then held
            self.index = due
            _, offset_deg, factor = self.actions[due] if due >= 0 else (0.0, 0.0, 1.0)
            self.held = offset_decision(view, math.radians(offset_deg), factor)
        return self.held
