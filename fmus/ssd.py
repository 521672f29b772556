"""Reading an SSP's system structure (fmus.ssp flattens what is read): SystemStructure.ssd and the parameter
files it names (.ssv values, .ssm mappings) from the archive, every element with its SSD line, so that each
problem names the line, the component and the variable. Our own reader (lxml), not fmpy.ssp's: fmus.ssp
says why.
"""

from __future__ import annotations

import posixpath
import zipfile
from dataclasses import dataclass, field
from typing import Any

from usvcosim.contracts.errors import UserError
from usvcosim.fmus.units import BASE, Unit

SSD = "SystemStructure.ssd"
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
    "osp": "https://opensimulationplatform.com/SSP/OSPAnnotations",
}
TYPES = ("Real", "Float64", "Float32", "Integer", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64",
         "UInt64", "Boolean", "String", "Enumeration", "Binary", "Clock")
SOURCES = {"output", "calculatedParameter", "local", "constant"}  # an element connector data leaves
SINKS = {"input", "parameter", "structuralParameter"}  # an element connector data enters
PARAMETER_TYPES = {"Real": float, "Float64": float, "Float32": float, "Integer": int, "Int32": int, "Boolean": bool}


class SspError(UserError, ValueError):
    """An SSP that cannot run: every problem, each with the SSD's line, the component and the variable."""

    def __init__(self, path: str, problems: list[str]):
        self.problems = problems
        super().__init__(f"{path}:\n  " + "\n  ".join(problems))


@dataclass
class Connector:
    owner: tuple[str, ...]  # the element's path; () is the top system
    name: str
    kind: str
    type: str | None
    unit_name: str | None
    line: int


@dataclass
class Edge:
    system: tuple[str, ...]
    start: tuple[tuple[str, ...], str]
    end: tuple[tuple[str, ...], str]
    factor: float
    offset: float
    suppress_units: bool
    line: int


@dataclass
class Reader:
    archive: zipfile.ZipFile
    path: str
    problems: list[str] = field(default_factory=list)
    connectors: dict[tuple[tuple[str, ...], str], Connector] = field(default_factory=dict)
    components: dict[tuple[str, ...], tuple[str, int]] = field(default_factory=dict)  # path -> (source, line)
    systems: set[tuple[str, ...]] = field(default_factory=set)
    edges: list[Edge] = field(default_factory=list)
    bindings: list[tuple[int, int, tuple[str, ...], str, Any, str | None, int]] = field(default_factory=list)
    units: dict[str, Unit] = field(default_factory=dict)

    def problem(self, line: int, text: str) -> None:
        self.problems.append(f"{SSD}:{line}: {text}")

    def xml(self, member: str) -> Any:
        from lxml import etree

        try:
            with self.archive.open(member) as f:
                return etree.parse(f).getroot()
        except KeyError:
            raise SspError(self.path, [f"{member} is not in the archive"]) from None
        except etree.XMLSyntaxError as exc:
            raise SspError(self.path, [f"{member}: not valid XML: {exc}"]) from None

    # connectors, elements, connections, bindings
    def read_connectors(self, element: Any, owner: tuple[str, ...]) -> None:
        for c in element.findall("ssd:Connectors/ssd:Connector", NS):
            name, kind = c.get("name"), c.get("kind")
            typ = next((t for t in TYPES if c.find(f"ssc:{t}", NS) is not None), None)
            unit = None
            if typ is not None:
                unit = c.find(f"ssc:{typ}", NS).get("unit")
            if name is None or kind is None:
                self.problem(c.sourceline, "a connector needs a name and a kind")
                continue
            self.connectors[(owner, name)] = Connector(owner, name, kind, typ, unit, c.sourceline)

    def read_system(self, system: Any, path: tuple[str, ...], depth: int) -> None:
        self.systems.add(path)
        self.read_connectors(system, path)
        self.read_bindings(system, path, depth)
        for e in system.findall("ssd:Elements/*", NS):
            tag = e.tag.split("}")[-1]
            name = e.get("name")
            if name is None:
                self.problem(e.sourceline, f"a {tag} needs a name")
                continue
            if tag == "Component":
                typ = e.get("type", "application/x-fmu-sharedlibrary")
                if typ != "application/x-fmu-sharedlibrary":
                    self.problem(e.sourceline, f"component {name!r}: type {typ} is not supported (FMUs are)")
                    continue
                source = e.get("source")
                if source is None:
                    self.problem(e.sourceline, f"component {name!r} has no source")
                    continue
                member = posixpath.normpath(source)
                if member not in self.archive.namelist():
                    self.problem(e.sourceline, f"component {name!r}: {source} is not in the archive")
                    continue
                self.components[(*path, name)] = (member, e.sourceline)
                self.read_connectors(e, (*path, name))
                self.read_bindings(e, (*path, name), depth + 1, member)
            elif tag == "System":
                self.read_system(e, (*path, name), depth + 1)
            else:
                self.problem(e.sourceline, f"{tag} {name!r}: signal dictionaries are not supported")
        for c in system.findall("ssd:Connections/ssd:Connection", NS):
            ends = []
            for side in ("start", "end"):
                elem, conn = c.get(f"{side}Element"), c.get(f"{side}Connector")
                ends.append(((*path, elem) if elem else path, conn or ""))
            factor, offset = 1.0, 0.0
            t = c.find("ssc:LinearTransformation", NS)
            if t is None:
                t = c.find("ssd:LinearTransformation", NS)  # as some tools write it
            if t is not None:
                factor, offset = float(t.get("factor", 1.0)), float(t.get("offset", 0.0))
            for other in ("BooleanMappingTransformation", "IntegerMappingTransformation",
                          "EnumerationMappingTransformation"):
                if c.find(f"ssc:{other}", NS) is not None:
                    self.problem(c.sourceline, f"{other} is not supported (connections carry reals)")
            self.edges.append(Edge(path, ends[0], ends[1], factor, offset,
                                    c.get("suppressUnitConversion", "false") == "true", c.sourceline))

    def read_bindings(self, element: Any, owner: tuple[str, ...], depth: int, component: str | None = None) -> None:
        for order, b in enumerate(element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS)):
            prefix = b.get("prefix") or ""
            source = b.get("source")
            if source is not None:
                if b.get("sourceBase") == "component" and component is not None:
                    root = self._inside_component(component, source, b.sourceline)
                else:
                    root = self.xml(posixpath.normpath(source))
                if root is None:
                    continue
                sets = [root]
            else:
                sets = b.findall("ssd:ParameterValues/ssv:ParameterSet", NS)
            mapping = self.read_mapping(b)
            for ps in sets:
                for p in ps.findall("ssv:Parameters/ssv:Parameter", NS):
                    name = prefix + (p.get("name") or "")
                    value_type = next((t for t in PARAMETER_TYPES if p.find(f"ssv:{t}", NS) is not None), None)
                    if value_type is None:
                        self.problem(b.sourceline, f"parameter {name!r}: only Real, Integer and Boolean values "
                                     "are supported")
                        continue
                    v = p.find(f"ssv:{value_type}", NS)
                    raw = v.get("value")
                    if value_type == "Boolean":
                        value: Any = raw in ("true", "1")
                    else:
                        value = PARAMETER_TYPES[value_type](float(raw)) if value_type != "Real" else float(raw)
                    unit = v.get("unit")
                    if mapping is not None:
                        if name not in mapping:
                            continue
                        name, factor, offset = mapping[name]
                        if isinstance(value, float):
                            value = factor * value + offset
                    self.bindings.append((-depth, order, owner, name, value, unit, b.sourceline))

    def _inside_component(self, member: str, source: str, line: int) -> Any:
        import io

        from lxml import etree

        with self.archive.open(member) as f, zipfile.ZipFile(io.BytesIO(f.read())) as fmu:
            name = posixpath.normpath(source)
            if name not in fmu.namelist():
                self.problem(line, f"parameter source {source} is not in {member}")
                return None
            return etree.fromstring(fmu.read(name))

    def read_mapping(self, binding: Any) -> dict[str, tuple[str, float, float]] | None:
        m = binding.find("ssd:ParameterMapping", NS)
        if m is None:
            return None
        root = self.xml(posixpath.normpath(m.get("source"))) if m.get("source") else m.find("ssm:ParameterMapping", NS)
        out = {}
        for e in (root.findall("ssm:MappingEntry", NS) if root is not None else []):
            t = e.find("ssc:LinearTransformation", NS)
            factor, offset = (float(t.get("factor", 1.0)), float(t.get("offset", 0.0))) if t is not None else (1.0, 0.0)
            out[e.get("source")] = (e.get("target"), factor, offset)
        return out


def experiment(root: Any) -> tuple[float | None, float | None]:
    de = root.find("ssd:DefaultExperiment", NS)
    if de is None:
        return None, None
    stop = float(de.get("stopTime")) if de.get("stopTime") else None
    step = None
    for algo in de.iter(f"{{{NS['osp']}}}FixedStepAlgorithm"):
        step = float(algo.get("baseStepSize"))
    return step, stop


def read_units(root: Any) -> dict[str, Unit]:
    out = {}
    for u in root.findall("ssd:Units/ssc:Unit", NS):
        base = u.find("ssc:BaseUnit", NS)
        attrs = base.attrib if base is not None else {}
        out[u.get("name")] = Unit(u.get("name"), tuple(int(attrs.get(b, 0)) for b in BASE),
                                  float(attrs.get("factor", 1.0)), float(attrs.get("offset", 0.0)))
    return out
