"""The plant interface: what every plant FMU must offer, ours and the ones users bring.

Machine-readable (`PLANT_INTERFACE`, exported to contracts/schemas/plant_interface.json) and
checked by `check_plant_fmu` before any run starts: a mismatch names every missing or wrong
variable with its expected name, causality and type.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path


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

#: Outputs a plant may offer beyond the interface; recorded when present.
OPTIONAL_OUTPUTS: tuple[str, ...] = ("rpm", "nozzle_angle", "thrust", "tau_u", "tau_v", "tau_r")

INPUTS = tuple(v.name for v in PLANT_INTERFACE if v.causality == "input")
OUTPUTS = tuple(v.name for v in PLANT_INTERFACE if v.causality == "output")
PARAMETERS = tuple(v.name for v in PLANT_INTERFACE if v.causality == "parameter")

_REAL_TYPES = {"Real", "Float64", "Float32"}


class PlantInterfaceError(ValueError):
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


def fmi_version_of(path: str | Path) -> str:
    """The fmiVersion attribute of an FMU's modelDescription.xml (read before fmpy parses it: fmpy fails
    obscurely on FMI 1.0)."""
    import zipfile
    from xml.etree import ElementTree

    try:
        with zipfile.ZipFile(path) as z, z.open("modelDescription.xml") as f:
            for _, elem in ElementTree.iterparse(f, events=("start",)):
                return str(elem.get("fmiVersion", "unknown"))
    except (OSError, KeyError, zipfile.BadZipFile, ElementTree.ParseError) as exc:
        raise PlantInterfaceError(str(path), [f"not an FMU (a zip with a modelDescription.xml): {exc}"]) from None
    return "unknown"


def check_plant_fmu(path: str | Path) -> PlantFmuInfo:
    """Read the FMU's modelDescription and check it against PLANT_INTERFACE.

    Raises FileNotFoundError for a missing file and PlantInterfaceError naming every missing or
    wrong variable (name, causality, type) and a missing Co-Simulation interface.
    """
    from fmpy import read_model_description

    path = str(path)
    if not Path(path).exists():
        raise FileNotFoundError(f"plant FMU not found: {path}")
    version = fmi_version_of(path)
    if version not in ("2.0", "3.0"):
        raise PlantInterfaceError(path, [f"FMI {version} is not supported (FMI 2.0 and 3.0 are)"])
    try:
        md = read_model_description(path, validate=False)
    except Exception as exc:  # fmpy raises several types for broken archives / XML
        raise PlantInterfaceError(path, [f"cannot read modelDescription.xml: {exc}"]) from exc
    problems: list[str] = []
    if md.fmiVersion not in ("2.0", "3.0"):
        problems.append(f"FMI version {md.fmiVersion} is not supported (need 2.0 or 3.0)")
    if md.coSimulation is None:
        problems.append("no Co-Simulation interface (a plant FMU must support Co-Simulation)")
    by_name = {v.name: v for v in md.modelVariables}
    refs: dict[str, int] = {}
    for want in PLANT_INTERFACE:
        have = by_name.get(want.name)
        if have is None:
            problems.append(f"missing variable {want.name!r} (causality={want.causality}, type={want.type})")
            continue
        wrong = []
        if have.causality != want.causality:
            wrong.append(f"causality={have.causality}, expected {want.causality}")
        if have.type not in _REAL_TYPES:
            wrong.append(f"type={have.type}, expected {want.type}/Float64")
        if wrong:
            problems.append(f"variable {want.name!r}: " + "; ".join(wrong))
        refs[want.name] = have.valueReference
    if problems:
        raise PlantInterfaceError(path, problems)
    optional = tuple(
        n for n in OPTIONAL_OUTPUTS
        if n in by_name and by_name[n].causality == "output" and by_name[n].type in _REAL_TYPES
    )
    for n in optional:
        refs[n] = by_name[n].valueReference
    return PlantFmuInfo(
        path=path,
        fmi_version=md.fmiVersion,
        model_identifier=md.coSimulation.modelIdentifier,
        value_references=refs,
        optional_outputs=optional,
        model_name=md.modelName,
    )
