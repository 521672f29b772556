"""The plant service kind: one plant instance per vessel - an FMI 1.0, 2.0 or 3.0 FMU through fmpy, or an SSP
of several stepped by the master of fmus.system - behind the plant interface (fmus.plant)."""

from __future__ import annotations

from pathlib import Path

from usvcosim.contracts.overrides import ScenarioError
from usvcosim.contracts.plant import PlantFmuInfo, PlantInterfaceError
from usvcosim.contracts.scenario import Plant, Scenario
from usvcosim.contracts.topics import Key
from usvcosim.contracts.topology import per_vessel
from usvcosim.fmus.build import resolve
from usvcosim.fmus.plant import check_plant
from usvcosim.services.kinds import BuildContext, ServiceKind
from usvcosim.services.plant.core import PlantCore


def instances(scenario: Scenario) -> list[str]:
    """One plant per vessel (each steps its vessel as soon as that vessel's command is in), or one."""
    return ["plant"] if scenario.plant.placement == "central" else per_vessel("plant", scenario)


def plant_path(plant: Plant, scenario: Scenario) -> str:
    """The plant file of these settings (a built-in built here if needed)."""
    return str(resolve(plant.fmu, plant.fmi_version, scenario.source_dir))


def plant_files(scenario: Scenario) -> dict[str, str]:
    """Every vessel's plant file, by vessel."""
    return {v: plant_path(p, scenario) for v, p in scenario.plants().items()}


def key_of(scenario: Scenario, vessel: str) -> str:
    """The key path of a vessel's plant settings: its own `vessels[i].plant`, or `[plant]`."""
    i = next(i for i, v in enumerate(scenario.vessels) if v.name == vessel)
    return f"vessels[{i}].plant" if scenario.vessels[i].plant is not None else "plant"


def build(ctx: BuildContext) -> PlantCore:
    return PlantCore(ctx.scenario, ctx.run_id, plant_files(ctx.scenario), ctx.instance, ctx.vessel)


def check(scenario: Scenario) -> dict[str, PlantFmuInfo]:
    """Every vessel's plant checked as the plant will use it (fmus.plant.check_plant: the interface at its
    level, fmpy's validation, the binary loaded and stepped), once per distinct file and settings; a
    mismatch is named by its key path."""
    checked: dict[tuple[str, str], PlantFmuInfo] = {}
    infos: dict[str, PlantFmuInfo] = {}
    for vessel, plant in scenario.plants().items():
        key = key_of(scenario, vessel)
        path = plant_path(plant, scenario)
        if not Path(path).exists():
            raise ScenarioError("scenario", [f"{key}.fmu: no such file {path}"])
        settings = plant.model_dump_json(exclude={"placement"})
        if (path, settings) not in checked:
            try:
                checked[(path, settings)] = check_plant(path, plant, key)
            except PlantInterfaceError as exc:  # the scenario's settings against this file: said of the scenario
                raise ScenarioError("scenario", [*exc.problems, f"{key}.fmu: the plant checked is {path}"]) from None
        infos[vessel] = checked[(path, settings)]
    return infos


def prepare(scenario: Scenario) -> Scenario:
    """Build a built-in plant if needed and check every vessel's (`check`); every process then loads those
    checked files (never rebuilds them): the scenario returned names them by path."""
    check(scenario)
    plant = scenario.plant.model_copy(update={"fmu": plant_path(scenario.plant, scenario)})
    vessels = [v if v.plant is None or v.plant.fmu is None else v.model_copy(update={"plant": v.plant.model_copy(
        update={"fmu": plant_path(scenario.plant_of(v.name), scenario)})}) for v in scenario.vessels]
    return scenario.model_copy(update={"plant": plant, "vessels": vessels})


def links(vessel: str | None, key: Key, scenario: Scenario) -> tuple[str, ...]:
    """Commands (or references) reach the plant over `actuator`."""
    return ("actuator",) if key.topic in ("command", "reference") else ()


KIND = ServiceKind(core=PlantCore, instances=instances, build=build, after=("controller",), links=links,
                   prepare=prepare, description="the vessels' plants: FMUs, or SSPs of several")
