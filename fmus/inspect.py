"""What an FMU file offers, read from its modelDescription.xml (fmpy's reader): its FMI version, and whether
it meets the plant interface (contracts.plant) - every missing or wrong variable named."""

from __future__ import annotations

from pathlib import Path

from usvcosim.contracts.plant import OPTIONAL_OUTPUTS, PLANT_INTERFACE, REAL_TYPES, PlantFmuInfo, PlantInterfaceError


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
        raise PlantInterfaceError(path, ["no such file"])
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
        if have.type not in REAL_TYPES:
            wrong.append(f"type={have.type}, expected {want.type}/Float64")
        if wrong:
            problems.append(f"variable {want.name!r}: " + "; ".join(wrong))
        refs[want.name] = have.valueReference
    if problems:
        raise PlantInterfaceError(path, problems)
    optional = tuple(
        n for n in OPTIONAL_OUTPUTS
        if n in by_name and by_name[n].causality == "output" and by_name[n].type in REAL_TYPES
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
