"""Which service instances a scenario has, and how each core is built: one definition used by the
service processes, the runner and --in-process."""

from __future__ import annotations

from pathlib import Path

from contracts.scenario import Scenario
from services.runtime.core import Core


def controller_instances(scenario: Scenario) -> list[str]:
    """One controller per vessel (thesis 8.2), or one central controller (8.1)."""
    if scenario.formation.placement == "central":
        return ["controller"]
    return [f"controller@{v.name}" for v in scenario.vessels]


def primary_controller(scenario: Scenario) -> str | None:
    """The controller instance whose FormationStatus goes into timeseries.csv (vessel or None)."""
    return None if scenario.formation.placement == "central" else scenario.vessels[0].name


def colav_enabled(scenario: Scenario) -> bool:
    return scenario.mission is not None and bool(scenario.obstacles)


def colav_instances(scenario: Scenario) -> list[str]:
    if not colav_enabled(scenario):
        return []
    if scenario.colav.placement == "per-vessel":
        return [f"colav@{v.name}" for v in scenario.vessels]
    return ["colav"]


def colav_for(scenario: Scenario, controller_vessel: str | None) -> str | None:
    """The vessel segment of the COLAV status a controller reads (None = the central COLAV)."""
    return controller_vessel if scenario.colav.placement == "per-vessel" else None


def plant_instances(scenario: Scenario) -> list[str]:
    """One plant per vessel (each steps its vessel as soon as that vessel's command is in), or one."""
    if scenario.plant.placement == "central":
        return ["plant"]
    return [f"plant@{v.name}" for v in scenario.vessels]


def service_instances(scenario: Scenario) -> list[str]:
    """Instance names in start order: plant(s), traffic, COLAV, controller(s), recorder."""
    traffic = ["traffic"] if scenario.obstacles else []
    return [*plant_instances(scenario), *traffic, *colav_instances(scenario), *controller_instances(scenario),
            "recorder"]


#: Kinds that only observe: they are not part of the lockstep barrier after step 0 (no per-step
#: `done`), so the plant/controller loop never waits for file writing; step 0 waits for them once,
#: which proves that every route to them exists, and the runner waits for them again at the end.
OBSERVERS = frozenset({"recorder"})


def barrier_instances(scenario: Scenario) -> list[str]:
    return [i for i in service_instances(scenario) if split_instance(i)[0] not in OBSERVERS]


def split_instance(instance: str) -> tuple[str, str | None]:
    kind, _, vessel = instance.partition("@")
    return kind, vessel or None


def build_core(instance: str, scenario: Scenario, run_id: str, out_dir: str | Path,
               fmu_path: str | None = None) -> Core:
    """The core of one service instance. The recorder's files are opened here, in `out_dir`."""
    kind, vessel = split_instance(instance)
    if kind in ("plant", "controller", "colav") and vessel is not None and vessel not in {
            v.name for v in scenario.vessels}:
        raise ValueError(f"{instance}: no vessel {vessel!r} in the scenario")
    if kind == "plant":
        from services.plant.core import PlantCore

        return PlantCore(scenario, run_id, str(fmu_path or scenario.fmu_path()), instance, vessel)
    if kind == "controller":
        from services.controller.core import ControllerCore

        return ControllerCore(scenario, run_id, vessel)
    if kind == "traffic":
        from services.traffic.core import TrafficCore

        return TrafficCore(scenario, run_id, instance)
    if kind == "colav":
        from services.colav.core import ColavCore

        return ColavCore(scenario, run_id, vessel)
    if kind == "recorder":
        from services.recorder.core import RecorderCore
        from services.recorder.writer import RecordingWriter

        probe = RecorderCore(scenario, run_id, sink=None)  # type: ignore[arg-type]
        writer = RecordingWriter(out_dir, probe.columns(), {"run_id": run_id, "scenario": scenario.name},
                                 mcap=scenario.output.mcap)
        core = RecorderCore(scenario, run_id, writer, instance)
        core.finish = writer.close  # type: ignore[method-assign]
        return core
    known = "plant, traffic, colav[@VESSEL], controller[@VESSEL], recorder"
    raise ValueError(f"unknown service {instance!r} (known: {known})")
