"""What an FMU file offers, read from its modelDescription.xml (fmpy's reader): its FMI version, its
Co-Simulation model identifier and every variable with its causality, variability, type, start value and
unit (resolved through the FMU's own unit definitions, fmus.units)."""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from usvcosim.contracts.plant import PlantInterfaceError
from usvcosim.fmus.units import BASE, NAMED, Unit

SUPPORTED_VERSIONS = ("1.0", "2.0", "3.0")


@dataclass(frozen=True)
class VariableInfo:
    name: str
    value_reference: int
    causality: str  # input | output | parameter | calculatedParameter | local | independent
    variability: str
    type: str
    start: float | None
    initial: str | None
    unit: Unit | None  # None: no unit declared, or one fmus.units does not know
    unit_name: str | None  # as declared

    @property
    def settable_before_start(self) -> bool:
        """A value may be given before initialization (a parameter, an input, or a variable with a start value
        that is exact or approximate; SSP 1.0's rule for parameter bindings)."""
        if self.variability == "constant":
            return False
        return self.causality in ("parameter", "input") or self.initial in ("exact", "approx") or (
            self.initial is None and self.start is not None and self.causality not in ("output", "independent"))


@dataclass(frozen=True)
class FmuDescription:
    path: str
    fmi_version: str
    model_name: str
    model_identifier: str
    guid: str
    variables: dict[str, VariableInfo]
    model_description: Any  # fmpy's, for instantiation


def fmi_version_of(path: str | Path) -> str:
    """The fmiVersion attribute of an FMU's modelDescription.xml (read before fmpy parses it)."""
    from xml.etree import ElementTree

    try:
        with zipfile.ZipFile(path) as z, z.open("modelDescription.xml") as f:
            for _, elem in ElementTree.iterparse(f, events=("start",)):
                return str(elem.get("fmiVersion", "unknown"))
    except (OSError, KeyError, zipfile.BadZipFile, ElementTree.ParseError) as exc:
        raise PlantInterfaceError(str(path), [f"not an FMU (a zip with a modelDescription.xml): {exc}"]) from None
    return "unknown"


def _units(md: Any) -> dict[str, Unit]:
    out: dict[str, Unit] = {}
    for u in getattr(md, "unitDefinitions", None) or []:
        base = getattr(u, "baseUnit", None)
        if base is None:
            if u.name in NAMED:
                out[u.name] = NAMED[u.name]
            continue
        exps = tuple(int(getattr(base, b, 0) or 0) for b in BASE)
        out[u.name] = Unit(u.name, exps, float(getattr(base, "factor", 1.0) or 1.0),
                           float(getattr(base, "offset", 0.0) or 0.0))
    return out


def _number(x: Any) -> float | None:
    try:
        return float(x) if x is not None else None
    except (TypeError, ValueError):
        return None


def describe_fmu(path: str | Path) -> FmuDescription:
    """Read an FMU's modelDescription: raises PlantInterfaceError for a file that is not an FMU, an FMI
    version other than 1.0, 2.0 and 3.0, or an FMU without Co-Simulation."""
    from fmpy import read_model_description

    path = str(path)
    if not Path(path).exists():
        raise PlantInterfaceError(path, ["no such file"])
    version = fmi_version_of(path)
    if version not in SUPPORTED_VERSIONS:
        raise PlantInterfaceError(path, [f"FMI {version} is not supported (FMI 1.0, 2.0 and 3.0 are)"])
    try:
        md = read_model_description(path, validate=False)
    except Exception as exc:  # fmpy raises several types for broken archives / XML
        raise PlantInterfaceError(path, [f"cannot read modelDescription.xml: {exc}"]) from exc
    if md.coSimulation is None:
        raise PlantInterfaceError(path, ["no Co-Simulation interface (a plant FMU must support Co-Simulation)"])
    units = _units(md)
    variables = {}
    for v in md.modelVariables:
        unit_name = v.unit or (getattr(v.declaredType, "unit", None) if v.declaredType is not None else None)
        variables[v.name] = VariableInfo(
            name=v.name, value_reference=int(v.valueReference), causality=v.causality, variability=v.variability,
            type=v.type, start=_number(v.start), initial=v.initial, unit_name=unit_name,
            unit=(units.get(unit_name) or NAMED.get(unit_name)) if unit_name is not None else None)
    return FmuDescription(path=path, fmi_version=md.fmiVersion, model_name=md.modelName,
                          model_identifier=md.coSimulation.modelIdentifier, guid=md.guid, variables=variables,
                          model_description=md)
