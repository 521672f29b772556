"""Who reads whom in a scenario: a pure function of the scenario, the same in the runner, every
service process, --in-process and an external participant. Which instances each service kind has is
the kind's own declaration (its `instances`, in its package); the registry of service kinds
(usvcosim.services.kinds) lists them and turns them into cores.

Instance names are `KIND` or `KIND@VESSEL` (`controller@odin`).
"""

from __future__ import annotations

from usvcosim.contracts import topics
from usvcosim.contracts.scenario import Scenario


def split_instance(instance: str) -> tuple[str, str | None]:
    """`controller@odin` -> ("controller", "odin"); `colav` -> ("colav", None)."""
    kind, _, vessel = instance.partition("@")
    return kind, vessel or None


def per_vessel(kind: str, scenario: Scenario) -> list[str]:
    return [f"{kind}@{v.name}" for v in scenario.vessels]


def primary_controller(scenario: Scenario) -> str | None:
    """The vessel of the controller whose FormationStatus goes into timeseries.csv (None: the central one)."""
    return None if scenario.formation.placement == "central" else scenario.vessels[0].name


def colav_enabled(scenario: Scenario) -> bool:
    """COLAV updates the formation's route: it needs a mission and something to avoid."""
    return scenario.mission is not None and bool(scenario.obstacles)


def colav_for(scenario: Scenario, controller_vessel: str | None) -> str | None:
    """The vessel segment of the COLAV status a controller reads (None = the central COLAV)."""
    return controller_vessel if scenario.colav.placement == "per-vessel" else None


def primary_colav(scenario: Scenario) -> str | None:
    """The COLAV instance whose decisions and encounter log the recording and summary report."""
    if not colav_enabled(scenario):
        return None
    vessel = colav_for(scenario, primary_controller(scenario))
    return f"colav@{vessel}" if vessel else "colav"


def state_link(receiver_vessel: str | None, state_vessel: str) -> tuple[str, ...]:
    """The logical link a vessel's state crosses to a controller or COLAV: `nav` to its own vessel's
    (or a central) instance, `radio` to another vessel's."""
    return ("nav",) if receiver_vessel is None or state_vessel == receiver_vessel else ("radio",)


def command_key(scenario: Scenario, run_id: str, vessel: str) -> str:
    """The key of a vessel's commands, by the level its plant meets (plant.interface): both jets' demands
    (`command`, ActuatorCommand) or the guidance's references (`reference`, ReferenceCommand)."""
    if scenario.plant_of(vessel).interface == "reference":
        return topics.reference(run_id, vessel)
    return topics.command(run_id, vessel)
