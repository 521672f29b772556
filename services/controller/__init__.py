"""The controller service kind: guidance (a plan, or NSB formation guidance, thesis ch. 6) feeding the
thesis ch. 4 autopilot of each vessel it commands."""

from __future__ import annotations

from usvcosim.contracts.scenario import Scenario
from usvcosim.contracts.topics import Key
from usvcosim.contracts.topology import controller_instances, state_link
from usvcosim.services.controller.core import ControllerCore
from usvcosim.services.kinds import BuildContext, ServiceKind


def build(ctx: BuildContext) -> ControllerCore:
    return ControllerCore(ctx.scenario, ctx.run_id, ctx.vessel)


def links(vessel: str | None, key: Key, scenario: Scenario) -> tuple[str, ...]:
    """States over nav / radio, COLAV decisions over `colav`."""
    if key.topic == "state":
        return state_link(vessel, key.vessel)
    if key.topic == "colav":
        return ("colav",)
    return ()


KIND = ServiceKind(core=ControllerCore, order=30, instances=controller_instances, build=build, links=links,
                   description="guidance and the thesis ch. 4 autopilot")
