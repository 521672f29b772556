"""A sonar service kind: every step, the obstacles within `range_m` of the formation's barycenter, as
contacts (range and bearing, a message of its own) and as obstacle tracks on its own key, which COLAV
reads with `colav.tracks_from = "sonar"`.

    [kinds.sonar]
    range_m = 400.0

The whole walk of adding a kind: this package, one entry point (pyproject.toml), its messages."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import ClassVar

from pydantic import BaseModel, ConfigDict, Field

from usvcosim.contracts import topics
from usvcosim.contracts.base import Finite, Strict
from usvcosim.contracts.messages import Message, ObstacleTracks, VesselState
from usvcosim.contracts.scenario import Scenario
from usvcosim.services.core import Core, Need, Outputs, all_of
from usvcosim.services.kinds import BuildContext, ServiceKind


class SonarSettings(BaseModel):
    """The `[kinds.sonar]` table."""

    model_config = ConfigDict(extra="forbid")
    range_m: float = Field(1000.0, gt=0.0, description="Obstacles closer than this to the barycenter are seen")


class SonarContact(Strict):
    name: str
    range_m: Finite
    bearing_rad: Finite


class SonarContacts(Message):
    """What the sonar saw at t_k."""

    topic: ClassVar[str] = "contacts"
    contacts: list[SonarContact]


def contacts_key(run_id: str) -> str:
    return topics.key(run_id, "sonar", "contacts")


class SonarCore(Core):
    kind = "sonar"
    messages = (SonarContacts, ObstacleTracks)

    def __init__(self, scenario: Scenario, run_id: str, settings: SonarSettings):
        super().__init__("sonar", run_id, scenario)
        self.range_m = settings.range_m
        self._states = [topics.state(run_id, v.name) for v in scenario.vessels]
        self._truth = topics.tracks(run_id, ground_truth=True)
        self._contacts, self._tracks = self.keys_published(scenario, run_id, None)

    @classmethod
    def keys_published(cls, scenario: Scenario, run_id: str, vessel: str | None) -> list[str]:
        return [contacts_key(run_id), topics.tracks(run_id, source="sonar")]

    def subscriptions(self) -> list[str]:
        return [*self._states, self._truth]

    def needs(self, k: int) -> list[Need]:
        return [Need(key, k) for key in self.subscriptions()]

    def step(self, k: int, inputs: Mapping[str, Message | None]) -> Outputs:
        states = all_of(inputs, self._states, VesselState)
        truth = inputs.get(self._truth)
        if states is None or not isinstance(truth, ObstacleTracks):
            return []
        n = sum(s.north_m for s in states) / len(states)
        e = sum(s.east_m for s in states) / len(states)
        seen = [(t, math.hypot(t.north_m - n, t.east_m - e)) for t in truth.tracks]
        seen = [(t, r) for t, r in seen if r < self.range_m]
        self.steps += 1
        return [
            (self._contacts, SonarContacts(header=self.header(self._contacts, k), contacts=[
                SonarContact(name=t.name, range_m=r, bearing_rad=math.atan2(t.east_m - e, t.north_m - n))
                for t, r in seen])),
            (self._tracks, ObstacleTracks(header=self.header(self._tracks, k), ground_truth=False,
                                          tracks=[t for t, _ in seen])),
        ]


def build(ctx: BuildContext) -> SonarCore:
    assert isinstance(ctx.settings, SonarSettings)
    return SonarCore(ctx.scenario, ctx.run_id, ctx.settings)


KIND = ServiceKind(core=SonarCore, instances=lambda scenario: ["sonar"] if scenario.obstacles else [], build=build,
                   after=("traffic",), before=("colav",), settings=SonarSettings,
                   description="a sonar: the obstacles within range of the formation")
