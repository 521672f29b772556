"""The plant interface: what every plant FMU must offer, ours and the ones users bring.

Machine-readable (`PLANT_INTERFACE`, exported to contracts/schemas/plant_interface.json) and
checked against an FMU's modelDescription by `usvcosim.fmus.inspect.check_plant_fmu` before any run
starts: a mismatch names every missing or wrong variable with its expected name, causality and type.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from usvcosim.contracts.errors import UserError


@dataclass(frozen=True)
class InterfaceVariable:
    name: str
    causality: str  # input | output | parameter
    type: str  # Real (FMI 2.0) / Float64 (FMI 3.0)
    unit: str
    description: str


PLANT_INTERFACE: tuple[InterfaceVariable, ...] = (
    InterfaceVariable("throttle", "input", "Real", "1", "Throttle demand in [0, 1] (eq. 3.11)"),
    InterfaceVariable("nozzle", "input", "Real", "1", "Nozzle demand in [0, 1], 0.5 centred (eq. 3.15)"),
    InterfaceVariable("north", "output", "Real", "m", "North position x (NED)"),
    InterfaceVariable("east", "output", "Real", "m", "East position y (NED)"),
    InterfaceVariable("heading", "output", "Real", "rad", "Heading psi"),
    InterfaceVariable("surge", "output", "Real", "m/s", "Surge speed u (body)"),
    InterfaceVariable("sway", "output", "Real", "m/s", "Sway speed v (body)"),
    InterfaceVariable("yaw_rate", "output", "Real", "rad/s", "Yaw rate r"),
    InterfaceVariable("north_0", "parameter", "Real", "m", "Initial north position"),
    InterfaceVariable("east_0", "parameter", "Real", "m", "Initial east position"),
    InterfaceVariable("heading_0", "parameter", "Real", "rad", "Initial heading"),
    InterfaceVariable("surge_0", "parameter", "Real", "m/s", "Initial surge speed"),
    InterfaceVariable("sway_0", "parameter", "Real", "m/s", "Initial sway speed"),
    InterfaceVariable("yaw_rate_0", "parameter", "Real", "rad/s", "Initial yaw rate"),
)

#: The plant models built in (usvcosim.fmus.models builds them from C): a `plant.fmu` that names one of
#: these is built here; any other value is a path to an FMU file.
BUILTIN_PLANTS: tuple[str, ...] = ("odin-frigg-3dof", "odin-frigg-3dof-current")


def builtin_fmu(fmu: str) -> bool:
    """Whether a `plant.fmu` value names a built-in model rather than a path to a .fmu file."""
    return fmu in BUILTIN_PLANTS


#: Outputs a plant may offer beyond the interface; recorded when present.
OPTIONAL_OUTPUTS: tuple[str, ...] = ("rpm", "nozzle_angle", "thrust", "tau_u", "tau_v", "tau_r")

INPUTS = tuple(v.name for v in PLANT_INTERFACE if v.causality == "input")
OUTPUTS = tuple(v.name for v in PLANT_INTERFACE if v.causality == "output")
PARAMETERS = tuple(v.name for v in PLANT_INTERFACE if v.causality == "parameter")

#: The FMI types a Real interface variable may have (FMI 2.0 Real, FMI 3.0 Float64 / Float32).
REAL_TYPES = frozenset({"Real", "Float64", "Float32"})


class PlantInterfaceError(UserError, ValueError):
    """The FMU does not meet the plant interface; `problems` lists every mismatch."""

    def __init__(self, path: str, problems: list[str]):
        self.problems = problems
        super().__init__(f"{path} does not meet the plant interface:\n  " + "\n  ".join(problems))


@dataclass(frozen=True)
class PlantFmuInfo:
    path: str
    fmi_version: str  # "2.0" | "3.0"
    model_identifier: str
    value_references: dict[str, int]
    optional_outputs: tuple[str, ...]
    model_name: str


def interface_as_json() -> dict:
    """The interface as a plain JSON document (for non-Python tools)."""
    return {
        "title": "usvcosim plant FMU interface",
        "description": "Variables every plant FMU must declare (FMI 2.0 Real or FMI 3.0 Float64), "
        "Co-Simulation, with these causalities.",
        "variables": [asdict(v) for v in PLANT_INTERFACE],
        "optional_outputs": list(OPTIONAL_OUTPUTS),
    }
