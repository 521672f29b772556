"""The plant interface: what the bus needs of a plant, and how a plant FMU (or a system of FMUs, an SSP)
offers it.

The interface is a set of named signals in the bus's units (`INTERFACE`): the commands a plant takes - at
the **actuator** level both jets' demands (`throttle`, `nozzle`: the thesis's autopilot runs in the
controller), at the **reference** level the references of a plant that brings its own low-level control
(`surge_ref` and `heading_ref` or `yaw_rate_ref`: the thesis's autopilot is not run) - the motion it reports
(`north` ... `yaw_rate`), what it may report besides (`rpm` ... `tau_r`) and the initial state the scenario
sets (`north_0` ... `yaw_rate_0`). A scenario maps each signal to one of the plant's variables
(`plant.variables`, contracts.scenario.PlantSignal: a name, a linear conversion, a neutral input); by default
each is the variable of its own name, so the built-in plants need no mapping.

Machine-readable (exported to contracts/schemas/plant_interface.json) and checked against an FMU's
modelDescription or an SSP's connectors by `usvcosim.fmus.plant.check_plant` before any run starts: every
mismatch is named with its key path, expected causality, type and unit.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

from usvcosim.contracts.errors import UserError

Level = Literal["actuator", "reference"]


@dataclass(frozen=True)
class InterfaceVariable:
    name: str
    causality: str  # input | output | parameter
    type: str  # Real (FMI 1.0 / 2.0) / Float64 (FMI 3.0)
    unit: str  # the bus's unit (SI; rpm for shaft speed)
    description: str
    role: str  # actuator | reference (inputs), state | optional (outputs), initial (parameters)
    neutral: float | None = None  # inputs: the value held before the first command


INTERFACE: tuple[InterfaceVariable, ...] = (
    InterfaceVariable("throttle", "input", "Real", "1", "Throttle demand in [0, 1] (eq. 3.11)", "actuator", 0.0),
    InterfaceVariable("nozzle", "input", "Real", "1", "Nozzle demand in [0, 1], 0.5 centred (eq. 3.15)",
                      "actuator", 0.5),
    InterfaceVariable("surge_ref", "input", "Real", "m/s", "Surge speed reference (the guidance's U_d, 6.32)",
                      "reference"),
    InterfaceVariable("heading_ref", "input", "Real", "rad", "Heading reference psi_d (the guidance's course)",
                      "reference"),
    InterfaceVariable("yaw_rate_ref", "input", "Real", "rad/s", "Yaw rate reference r_d (4.6-4.7)", "reference",
                      0.0),
    InterfaceVariable("north", "output", "Real", "m", "North position x (NED)", "state"),
    InterfaceVariable("east", "output", "Real", "m", "East position y (NED)", "state"),
    InterfaceVariable("heading", "output", "Real", "rad", "Heading psi", "state"),
    InterfaceVariable("surge", "output", "Real", "m/s", "Surge speed u (body)", "state"),
    InterfaceVariable("sway", "output", "Real", "m/s", "Sway speed v (body)", "state"),
    InterfaceVariable("yaw_rate", "output", "Real", "rad/s", "Yaw rate r", "state"),
    InterfaceVariable("rpm", "output", "Real", "rpm", "Shaft speed after the rate limit (eq. 3.12)", "optional"),
    InterfaceVariable("nozzle_angle", "output", "Real", "rad", "Nozzle angle after the rate limit (eq. 3.16)",
                      "optional"),
    InterfaceVariable("thrust", "output", "Real", "N", "Thrust of one jet (eq. 3.13)", "optional"),
    InterfaceVariable("tau_u", "output", "Real", "N", "Surge force (eq. 3.17a)", "optional"),
    InterfaceVariable("tau_v", "output", "Real", "N", "Sway force (eq. 3.17b)", "optional"),
    InterfaceVariable("tau_r", "output", "Real", "N.m", "Yaw moment (eq. 3.18)", "optional"),
    InterfaceVariable("north_0", "parameter", "Real", "m", "Initial north position", "initial"),
    InterfaceVariable("east_0", "parameter", "Real", "m", "Initial east position", "initial"),
    InterfaceVariable("heading_0", "parameter", "Real", "rad", "Initial heading", "initial"),
    InterfaceVariable("surge_0", "parameter", "Real", "m/s", "Initial surge speed", "initial"),
    InterfaceVariable("sway_0", "parameter", "Real", "m/s", "Initial sway speed", "initial"),
    InterfaceVariable("yaw_rate_0", "parameter", "Real", "rad/s", "Initial yaw rate", "initial"),
)
BY_NAME: dict[str, InterfaceVariable] = {v.name: v for v in INTERFACE}


def names(role: str) -> tuple[str, ...]:
    return tuple(v.name for v in INTERFACE if v.role == role)


ACTUATOR_INPUTS = names("actuator")
REFERENCE_INPUTS = names("reference")
OUTPUTS = names("state")
OPTIONAL_OUTPUTS = names("optional")
PARAMETERS = names("initial")
#: The interface a plant must meet at each level: every one of these (the reference level also needs
#: `heading_ref` or `yaw_rate_ref`, `REFERENCE_ONE_OF`).
REQUIRED: dict[str, tuple[str, ...]] = {"actuator": ACTUATOR_INPUTS + OUTPUTS + PARAMETERS,
                                        "reference": ("surge_ref",) + OUTPUTS + PARAMETERS}
REFERENCE_ONE_OF = ("heading_ref", "yaw_rate_ref")
#: The variables of the actuator level, in order (the built-in plants' own names)
PLANT_INTERFACE: tuple[InterfaceVariable, ...] = tuple(BY_NAME[n] for n in REQUIRED["actuator"])

#: The plant models built in (usvcosim.fmus.models builds them from C): a `plant.fmu` that names one of
#: these is built here; any other value is a path to an .fmu or .ssp file.
BUILTIN_PLANTS: tuple[str, ...] = ("odin-frigg-3dof", "odin-frigg-3dof-current", "odin-frigg-hull-jets")
PLANT_FILE_SUFFIXES = (".fmu", ".ssp")


def builtin_fmu(fmu: str) -> bool:
    """Whether a `plant.fmu` value names a built-in model rather than a path to an .fmu or .ssp file."""
    return fmu in BUILTIN_PLANTS


#: The FMI types a Real interface variable may have (FMI 1.0 / 2.0 Real, FMI 3.0 Float64 / Float32).
REAL_TYPES = frozenset({"Real", "Float64", "Float32"})


class PlantInterfaceError(UserError, ValueError):
    """The FMU does not meet the plant interface; `problems` lists every mismatch."""

    def __init__(self, path: str, problems: list[str]):
        self.problems = problems
        super().__init__(f"{path} does not meet the plant interface:\n  " + "\n  ".join(problems))


@dataclass(frozen=True)
class Binding:
    """One interface signal bound to a plant variable: the plant's value = scale x the bus's + offset."""

    variable: str
    scale: float = 1.0
    offset: float = 0.0

    @property
    def identity(self) -> bool:
        return self.scale == 1.0 and self.offset == 0.0


@dataclass(frozen=True)
class PlantFmuInfo:
    """What a checked plant file offers: its kind (an FMU, or an SSP of several), FMI version (of its
    components, `1.0+2.0` when mixed), model name, the level it meets and every interface signal it has,
    bound to its variable (`bindings`; the optional outputs it lacks are absent)."""

    path: str
    fmi_version: str
    model_identifier: str
    model_name: str
    level: Level = "actuator"
    bindings: tuple[tuple[str, Binding], ...] = ()
    kind: Literal["fmu", "ssp"] = "fmu"
    components: tuple[str, ...] = ()

    @property
    def optional_outputs(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.bindings if n in OPTIONAL_OUTPUTS)

    def binding(self, name: str) -> Binding | None:
        return dict(self.bindings).get(name)


def interface_as_json() -> dict:
    """The interface as a plain JSON document (for non-Python tools)."""
    return {
        "title": "usvcosim plant interface",
        "description": "The signals a plant offers the bus, in the bus's units (FMI 1.0 / 2.0 Real or FMI 3.0 "
        "Float64; an FMU's or an SSP's variables, mapped by plant.variables: plant value = scale x bus value + "
        "offset). The actuator level needs throttle and nozzle, the reference level surge_ref and heading_ref "
        "or yaw_rate_ref; both need the state outputs and the initial-state parameters.",
        "variables": [asdict(v) for v in INTERFACE],
        "required": REQUIRED,
        "reference_one_of": list(REFERENCE_ONE_OF),
        "optional_outputs": list(OPTIONAL_OUTPUTS),
    }
