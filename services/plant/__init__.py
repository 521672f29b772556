"""The plant service kind: one FMU instance per vessel (FMI 2.0 or 3.0 through fmpy)."""

from __future__ import annotations

from pathlib import Path

from usvcosim.contracts.overrides import ScenarioError
from usvcosim.contracts.scenario import Scenario
from usvcosim.contracts.topics import Key
from usvcosim.contracts.topology import per_vessel
from usvcosim.fmus.build import resolve
from usvcosim.fmus.inspect import check_plant_fmu
from usvcosim.services.kinds import BuildContext, ServiceKind
from usvcosim.services.plant.core import PlantCore
from usvcosim.services.plant.fmu import check_loadable


def instances(scenario: Scenario) -> list[str]:
    """One plant per vessel (each steps its vessel as soon as that vessel's command is in), or one."""
    return ["plant"] if scenario.plant.placement == "central" else per_vessel("plant", scenario)


def fmu_file(scenario: Scenario) -> str:
    return str(resolve(scenario.plant.fmu, scenario.plant.fmi_version, scenario.source_dir))


def build(ctx: BuildContext) -> PlantCore:
    return PlantCore(ctx.scenario, ctx.run_id, fmu_file(ctx.scenario), ctx.instance, ctx.vessel)


def prepare(scenario: Scenario) -> Scenario:
    """Build a built-in FMU if needed; check it against the plant interface and fmpy's validation; load,
    instantiate and initialise its binary with the scenario's parameters (a name the FMU does not have
    is named by its key path). Every process then loads that one checked file (never rebuilds it)."""
    from fmpy import read_model_description

    path = fmu_file(scenario)
    if not Path(path).exists():
        raise ScenarioError("scenario", [f"plant.fmu: no such file {path}"])
    info = check_plant_fmu(path)
    names = {v.name for v in read_model_description(path, validate=False).modelVariables}
    unknown = sorted(set(scenario.plant.parameters) - names)
    if unknown:
        raise ScenarioError("scenario", [f"plant.parameters.{n}: {info.model_name} has no variable {n!r}"
                                         for n in unknown])
    check_loadable(path, scenario.plant.parameters)
    return scenario.model_copy(update={"plant": scenario.plant.model_copy(update={"fmu": path})})


def links(vessel: str | None, key: Key, scenario: Scenario) -> tuple[str, ...]:
    """Commands reach the plant over `actuator`."""
    return ("actuator",) if key.topic == "command" else ()


KIND = ServiceKind(core=PlantCore, instances=instances, build=build, after=("controller",), links=links,
                   prepare=prepare, description="the vessels' FMU instances")
