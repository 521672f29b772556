"""The colav service kind: constant avoidance angle with COLREGs for the formation (thesis ch. 5)."""

from __future__ import annotations

from usvcosim.contracts import topics
from usvcosim.contracts.scenario import Scenario
from usvcosim.contracts.topics import Key
from usvcosim.contracts.topology import colav_instances, state_link
from usvcosim.services.colav.core import ColavCore
from usvcosim.services.kinds import BuildContext, ServiceKind


def build(ctx: BuildContext) -> ColavCore:
    return ColavCore(ctx.scenario, ctx.run_id, ctx.vessel)


def links(vessel: str | None, key: Key, scenario: Scenario) -> tuple[str, ...]:
    """States over nav / radio; the sensed tracks over `sensor`, and to every vessel but the first
    (which senses them) relayed over `radio` as well."""
    if key.topic == "state":
        return state_link(vessel, key.vessel)
    if key.topic == "tracks" and key.vessel == topics.NONE:
        return ("sensor",) if vessel is None or vessel == scenario.vessels[0].name else ("sensor", "radio")
    return ()


KIND = ServiceKind(core=ColavCore, order=20, instances=colav_instances, build=build, links=links,
                   description="constant avoidance angle + COLREGs for the formation as one system")
