"""Which service instances a scenario has and who reads whom: a pure function of the scenario, the
same in the runner, every service process, --in-process and an external participant.

Instance names are `KIND` or `KIND@VESSEL` (`controller@odin`); the registry of service kinds
(usvcosim.services.kinds) turns them into cores.
"""

from __future__ import annotations

from usvcosim.contracts.scenario import Scenario


def split_instance(instance: str) -> tuple[str, str | None]:
    """`controller@odin` -> ("controller", "odin"); `colav` -> ("colav", None)."""
    kind, _, vessel = instance.partition("@")
    return kind, vessel or None


def per_vessel(kind: str, scenario: Scenario) -> list[str]:
    return [f"{kind}@{v.name}" for v in scenario.vessels]


def plant_instances(scenario: Scenario) -> list[str]:
    """One plant per vessel (each steps its vessel as soon as that vessel's command is in), or one."""
    return ["plant"] if scenario.plant.placement == "central" else per_vessel("plant", scenario)


def controller_instances(scenario: Scenario) -> list[str]:
    """One controller per vessel (thesis 8.2), or one central controller (8.1)."""
    return ["controller"] if scenario.formation.placement == "central" else per_vessel("controller", scenario)


def primary_controller(scenario: Scenario) -> str | None:
    """The vessel of the controller whose FormationStatus goes into timeseries.csv (None: the central one)."""
    return None if scenario.formation.placement == "central" else scenario.vessels[0].name


def traffic_enabled(scenario: Scenario) -> bool:
    return bool(scenario.obstacles)


def traffic_instances(scenario: Scenario) -> list[str]:
    return ["traffic"] if traffic_enabled(scenario) else []


def colav_enabled(scenario: Scenario) -> bool:
    """COLAV updates the formation's route: it needs a mission and something to avoid."""
    return scenario.mission is not None and bool(scenario.obstacles)


def colav_instances(scenario: Scenario) -> list[str]:
    if not colav_enabled(scenario):
        return []
    return per_vessel("colav", scenario) if scenario.colav.placement == "per-vessel" else ["colav"]


def colav_for(scenario: Scenario, controller_vessel: str | None) -> str | None:
    """The vessel segment of the COLAV status a controller reads (None = the central COLAV)."""
    return controller_vessel if scenario.colav.placement == "per-vessel" else None


def primary_colav(scenario: Scenario) -> str | None:
    """The COLAV instance whose decisions and encounter log the recording and summary report."""
    names = colav_instances(scenario)
    if not names:
        return None
    vessel = colav_for(scenario, primary_controller(scenario))
    return f"colav@{vessel}" if vessel else "colav"


def recorder_instances(scenario: Scenario) -> list[str]:
    return ["recorder"]


def live_instances(scenario: Scenario) -> list[str]:
    """The live view's observer, when the scenario asks for one (`output.live`, `usvcosim run --live`)."""
    return ["live"] if scenario.output.live else []


def state_link(receiver_vessel: str | None, state_vessel: str) -> tuple[str, ...]:
    """The logical link a vessel's state crosses to a controller or COLAV: `nav` to its own vessel's
    (or a central) instance, `radio` to another vessel's."""
    return ("nav",) if receiver_vessel is None or state_vessel == receiver_vessel else ("radio",)
