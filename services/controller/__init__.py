"""The controller service kind: guidance (a plan, or NSB formation guidance, thesis ch. 6) feeding the
thesis ch. 4 autopilot of each vessel it commands."""

from __future__ import annotations

from usvcosim.contracts.scenario import Scenario
from usvcosim.contracts.topics import Key
from usvcosim.contracts.topology import per_vessel, state_link
from usvcosim.services.controller.core import ControllerCore
from usvcosim.services.kinds import BuildContext, ServiceKind


def instances(scenario: Scenario) -> list[str]:
    """One controller per vessel (thesis 8.2), or one central controller (8.1)."""
    return ["controller"] if scenario.formation.placement == "central" else per_vessel("controller", scenario)


def build(ctx: BuildContext) -> ControllerCore:
    return ControllerCore(ctx.scenario, ctx.run_id, ctx.vessel)


def links(vessel: str | None, key: Key, scenario: Scenario) -> tuple[str, ...]:
    """States over nav / radio, COLAV decisions over `colav`."""
    if key.topic == "state":
        return state_link(vessel, key.vessel)
    if key.topic == "colav":
        return ("colav",)
    return ()


KIND = ServiceKind(core=ControllerCore, instances=instances, build=build, after=("colav",), links=links,
                   description="guidance and the thesis ch. 4 autopilot")
