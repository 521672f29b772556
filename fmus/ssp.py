"""A plant of several FMUs from an SSP archive (SSP 1.0; SSP 2.0 where its files say the same): the system
structure read from SystemStructure.ssd, checked against its components' FMUs and flattened into what a
fixed-step master steps (fmus.system): the components, every connection from a component's output to
another's input, and the system's own connectors (inputs, outputs, parameters) bound to the components'
variables, each with the linear conversion its units and transformations make.

Our own reader (lxml, which fmpy already needs), not fmpy.ssp's: fmpy's reads SSP 1.0 namespaces only
through a fixed schema, drops a connection's LinearTransformation (it looks in the wrong namespace), keeps
no connector types or units and no line numbers, and cannot say which line of the SSD is wrong. Every
problem here names the SSD's line, the component and the variable.

Supported: components that are FMI 1.0, 2.0 or 3.0 Co-Simulation FMUs in the archive (mixed freely);
connectors of type Real / Float64 / Float32 (connections carry reals; parameters may also be Integer or
Boolean); LinearTransformation and unit conversion (SSD `<Units>`, the FMUs' unit definitions, fmus.units)
on connections; parameter bindings inline or from .ssv files in the archive (`sourceBase` SSD or
component), with a prefix and a parameter mapping (.ssm, with its transformations), in the SSP's order of
precedence; nested systems (flattened); signal dictionaries are not.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from usvcosim.contracts.errors import UserError
from usvcosim.contracts.plant import REAL_TYPES
from usvcosim.fmus.inspect import FmuDescription, VariableInfo, describe_fmu
from usvcosim.fmus.ssd import NS, SINKS, SOURCES, SSD, Reader, SspError, experiment, read_units
from usvcosim.fmus.units import NAMED, ConversionError, Unit, conversion


@dataclass(frozen=True)
class Target:
    """Where a value goes or comes from: a component's variable and the conversion on the way
    (value there = factor x value here + offset)."""

    component: str
    variable: str
    factor: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class Link:
    """A component's output to another component's input: input = factor x output + offset."""

    source: tuple[str, str]
    target: tuple[str, str]
    factor: float = 1.0
    offset: float = 0.0
    line: int = 0


@dataclass(frozen=True)
class Signal:
    """One of the system's own connectors: `targets` (an input or a parameter: the component variables it
    sets, value there = factor x value here + offset) or `source` (an output: value here = factor x the
    component's + offset)."""

    name: str
    kind: str
    unit: Unit | None
    unit_name: str | None
    targets: tuple[Target, ...] = ()
    source: Target | None = None


@dataclass
class FlatSystem:
    """An SSP flattened for a master: its components in the SSD's order, the links between them, the
    system's signals, and the start values the parameter bindings give each component."""

    path: str
    name: str
    version: str
    components: dict[str, str]  # name (dotted for nested systems) -> FMU member of the archive
    descriptions: dict[str, FmuDescription]
    links: list[Link]
    signals: dict[str, Signal]
    start_values: dict[str, dict[str, Any]]  # component -> variable -> value
    step_size: float | None = None  # the OSP annotation's baseStepSize, if any
    stop_time: float | None = None
    notes: list[str] = field(default_factory=list)  # what was read but has no effect (an unmatched parameter)

    def variable(self, name: str) -> tuple[str, VariableInfo] | None:
        """`component.variable` (the SSP's hierarchical name) -> (component, its variable)."""
        for comp in sorted(self.components, key=len, reverse=True):
            if name.startswith(comp + "."):
                info = self.descriptions[comp].variables.get(name[len(comp) + 1:])
                return (comp, info) if info is not None else None
        return None

    @property
    def fmi_versions(self) -> str:
        return "+".join(sorted({d.fmi_version for d in self.descriptions.values()}))


# --- flattening -----------------------------------------------------------------------------------------
def read_ssp(path: str | Path, check_binaries: bool = True) -> FlatSystem:
    """Read, check and flatten an SSP archive. Raises SspError naming every problem."""
    import tempfile

    path = str(path)
    if not Path(path).is_file():
        raise SspError(path, ["no such file"])
    try:
        archive = zipfile.ZipFile(path)
    except zipfile.BadZipFile as exc:
        raise SspError(path, [f"not an SSP (a zip archive with a {SSD}): {exc}"]) from None
    with archive, tempfile.TemporaryDirectory(prefix="usvcosim-ssp-") as tmp:
        r = Reader(archive, path)
        root = r.xml(SSD)
        version = root.get("version", "1.0")
        if version.split(".")[0] not in ("1", "2"):
            raise SspError(path, [f"{SSD}: SSP version {version} is not supported (1.0 and 2.0 are)"])
        r.units = read_units(root)
        system = root.find("ssd:System", NS)
        if system is None:
            raise SspError(path, [f"{SSD}: no System"])
        r.read_system(system, (), 0)
        descriptions: dict[str, FmuDescription] = {}
        for comp, (member, line) in r.components.items():
            name = ".".join(comp)
            local = Path(tmp) / f"{len(descriptions)}.fmu"
            local.write_bytes(archive.read(member))
            try:
                d = describe_fmu(local)
            except UserError as exc:
                r.problem(line, f"component {name!r} ({member}): {'; '.join(getattr(exc, 'problems', [str(exc)]))}")
                continue
            if check_binaries:
                from usvcosim.fmus.instance import binary_path

                with zipfile.ZipFile(local) as z:
                    if binary_path(d) not in z.namelist():
                        have = sorted(n for n in z.namelist() if n.startswith("binaries/") and not n.endswith("/"))
                        r.problem(line, f"component {name!r} ({member}): no binary for this platform "
                                  f"({binary_path(d)}; it has {', '.join(have) or 'none'})")
                        continue
            descriptions[name] = d
        step, stop = experiment(root)
        flat = _flatten(r, descriptions)
        if r.problems:
            raise SspError(path, r.problems)
        return FlatSystem(path=path, name=system.get("name") or root.get("name") or Path(path).stem, version=version,
                          components={".".join(c): m for c, (m, _) in r.components.items()},
                          descriptions=descriptions, links=flat[0], signals=flat[1], start_values=flat[2],
                          step_size=step, stop_time=stop, notes=flat[3])


Node = tuple[tuple[str, ...], str]


def _flatten(r: Reader, descriptions: dict[str, FmuDescription]
             ) -> tuple[list[Link], dict[str, Signal], dict[str, dict[str, Any]], list[str]]:
    comps = {c: ".".join(c) for c in r.components if ".".join(c) in descriptions}

    def var(node: Node) -> VariableInfo | None:
        owner, name = node
        return descriptions[comps[owner]].variables.get(name) if owner in comps else None

    # every connector: its kind and unit, checked against the FMU variable it names
    kinds: dict[Node, str] = {}
    units: dict[Node, tuple[Unit | None, str | None]] = {}
    for node, c in r.connectors.items():
        kinds[node] = c.kind
        unit = r.units.get(c.unit_name) or NAMED.get(c.unit_name) if c.unit_name else None
        if node[0] in comps:
            v = var(node)
            comp = comps[node[0]]
            if v is None:
                r.problem(c.line, f"component {comp!r} has no variable {c.name!r}")
                continue
            causality = "parameter" if v.causality == "parameter" else v.causality
            if c.kind != causality and not (c.kind == "parameter" and v.causality == "input"):
                r.problem(c.line, f"component {comp!r}, variable {c.name!r}: the connector is {c.kind}, the FMU's "
                          f"variable is {v.causality}")
            if c.type is not None and not (c.type in REAL_TYPES and v.type in REAL_TYPES) and c.type != v.type:
                r.problem(c.line, f"component {comp!r}, variable {c.name!r}: the connector is {c.type}, the FMU's "
                          f"variable is {v.type}")
            if unit is None and v.unit is not None and c.unit_name is None:
                unit = v.unit
                units[node] = (unit, v.unit_name)
                continue
        units[node] = (unit, c.unit_name)

    def kind_of(node: Node) -> str | None:
        if node in kinds:
            return kinds[node]
        v = var(node)  # a component variable the SSD connects without declaring a connector
        return ("parameter" if v.causality == "parameter" else v.causality) if v is not None else None

    def unit_of(node: Node) -> Unit | None:
        if node in units:
            return units[node][0]
        v = var(node)
        return v.unit if v is not None else None

    # each connection's direction, from the connectors' kinds and owners (start / end do not say it)
    incoming: dict[Node, tuple[Node, float, float, int]] = {}
    for e in r.edges:
        ends: list[Node | None] = []
        for node in (e.start, e.end):
            owner, name = node
            if owner not in r.systems and owner not in r.components:
                r.problem(e.line, f"connection: no element {'.'.join(owner)!r}")
                ends.append(None)
            elif kind_of(node) is None:
                where = f"component {comps.get(owner, '.'.join(owner))!r}" if owner in r.components else (
                    f"system {'.'.join(owner) or 'top'}")
                r.problem(e.line, f"connection: {where} has no variable or connector {name!r}")
                ends.append(None)
            else:
                ends.append(node)
        a, b = ends
        if a is None or b is None:
            continue
        src_dst = _direction(a, b, e.system, kind_of)
        if src_dst is None:
            src_dst = _direction(b, a, e.system, kind_of)
        if src_dst is None:
            r.problem(e.line, f"connection {_label(a, comps)} ({kind_of(a)}) - {_label(b, comps)} ({kind_of(b)}): "
                      "no data can flow between these kinds")
            continue
        src, dst = src_dst
        factor, offset = e.factor, e.offset
        us, ud = unit_of(src), unit_of(dst)
        if us is not None and ud is not None and not e.suppress_units and (us.factor, us.offset, us.exponents) != (
                ud.factor, ud.offset, ud.exponents):
            try:
                scale, shift = conversion(us, ud)
            except ConversionError as exc:
                r.problem(e.line, f"connection {_label(src, comps)} -> {_label(dst, comps)}: {exc}")
                continue
            factor, offset = factor * scale, factor * shift + offset  # the unit first, then the transformation
        if dst in incoming:
            r.problem(e.line, f"{_label(dst, comps)} has a connection already (line {incoming[dst][3]}): an input "
                      "takes one")
            continue
        if any(v is not None and v.type not in REAL_TYPES for v in (var(src), var(dst))):
            r.problem(e.line, f"connection {_label(src, comps)} -> {_label(dst, comps)}: only Real connections are "
                      "supported")
            continue
        incoming[dst] = (src, factor, offset, e.line)

    links: list[Link] = []
    signals_in: dict[str, list[Target]] = {}
    for dst, (_, _, _, line) in incoming.items():
        if dst[0] not in comps:
            continue  # a relay (a nested system's connector) or a system output, resolved below
        src, factor, offset = _compose(incoming, dst, comps)
        if src[0] in comps:
            links.append(Link((comps[src[0]], src[1]), (comps[dst[0]], dst[1]), factor, offset, line))
        elif src[0] == ():
            signals_in.setdefault(src[1], []).append(Target(comps[dst[0]], dst[1], factor, offset))
    signals: dict[str, Signal] = {}
    for (owner, name), c in r.connectors.items():
        if owner != ():
            continue
        unit, unit_name = units.get(((), name), (None, c.unit_name))
        if c.kind in ("output", "calculatedParameter", "local"):
            src, factor, offset = _compose(incoming, ((), name), comps)
            source = Target(comps[src[0]], src[1], factor, offset) if src[0] in comps else None
            if source is None:
                r.problem(c.line, f"system output {name!r} is connected to no component's variable")
            signals[name] = Signal(name, c.kind, unit, unit_name, source=source)
        else:
            signals[name] = Signal(name, c.kind, unit, unit_name, targets=tuple(signals_in.get(name, ())))

    # parameter values: bindings at a higher level first override; later ones at the same level override
    start: dict[str, dict[str, Any]] = {name: {} for name in comps.values()}
    notes: list[str] = []
    for _, _, owner, name, given, unit_name, line in sorted(r.bindings, key=lambda b: (b[0], b[1]), reverse=True):
        hits = _bound(owner, name, comps, descriptions, signals)
        if not hits:
            notes.append(f"{SSD}:{line}: parameter {name!r} matches no variable of "
                         f"{'.'.join(owner) or 'the system'} (ignored)")
        for comp, variable, f, o in hits:
            if variable in start[comp]:
                continue  # a binding of higher precedence set it
            value = given
            if isinstance(value, float) and unit_name is not None:
                vu = descriptions[comp].variables[variable].unit
                pu = r.units.get(unit_name) or NAMED.get(unit_name)
                if vu is not None and pu is not None:
                    try:
                        scale, shift = conversion(pu, vu)
                    except ConversionError as exc:
                        r.problem(line, f"parameter {name!r}: {exc}")
                        continue
                    value = scale * value + shift
            start[comp][variable] = f * value + o if isinstance(value, float) else value
    # every component input that is connected to nothing has a value to start from
    targets = {(t.component, t.variable) for s in signals.values() for t in s.targets}
    linked = {lk.target for lk in links}
    for comp, d in descriptions.items():
        for v in d.variables.values():
            if v.causality == "input" and v.start is None and (comp, v.name) not in linked | targets and \
                    v.name not in start.get(comp, {}):
                line = r.components[tuple(comp.split("."))][1] if tuple(comp.split(".")) in r.components else 0
                r.problem(line, f"component {comp!r}: input {v.name!r} is connected to nothing and has no start "
                          "value")
    return links, signals, start, notes


def _compose(incoming: dict[Node, tuple[Node, float, float, int]], node: Node, comps: dict[tuple[str, ...], str]
             ) -> tuple[Node, float, float]:
    """Follow `node`'s incoming connections back to a component's output or the top system's connector,
    composing their conversions: value at node = factor x value at source + offset."""
    factor, offset, seen = 1.0, 0.0, set()
    while node in incoming and node not in seen:
        seen.add(node)
        src, f, o, _ = incoming[node]
        # node = f * src + o, and what we had: value = factor * node + offset
        factor, offset = factor * f, factor * o + offset
        node = src
        if node[0] in comps:
            break
    return node, factor, offset


def _direction(a: Node, b: Node, system: tuple[str, ...], kind_of: Any) -> tuple[Node, Node] | None:
    """(source, destination) if data can flow from a to b in `system` (SSP 1.0's allowed connections)."""
    ka, kb = kind_of(a), kind_of(b)
    a_system, b_system = a[0] == system, b[0] == system
    a_out = ka in (SINKS | {"input"}) if a_system else ka in SOURCES | {"inout"}
    b_in = kb in ("output", "calculatedParameter", "local") if b_system else kb in SINKS | {"inout"}
    if a_system and b_system:
        return (a, b) if ka in ("input", "parameter", "structuralParameter") and kb in (
            "output", "calculatedParameter", "local") else None
    return (a, b) if a_out and b_in else None


def _label(node: Node, comps: dict[tuple[str, ...], str]) -> str:
    owner, name = node
    return f"{comps[owner]}.{name}" if owner in comps else (f"{'.'.join(owner)}.{name}" if owner else name)


def _bound(owner: tuple[str, ...], name: str, comps: dict[tuple[str, ...], str],
           descriptions: dict[str, FmuDescription], signals: dict[str, Signal]) -> list[tuple[str, str, float, float]]:
    """The component variables a parameter named `name` in `owner`'s binding sets: a variable of the component
    itself; in a system, a hierarchical `element.variable`, or one of the top system's connectors (the
    variables it is connected to, with their conversions)."""
    if owner in comps:
        comp = comps[owner]
        return [(comp, name, 1.0, 0.0)] if name in descriptions[comp].variables else []
    prefix = ".".join(owner)
    full = f"{prefix}.{name}" if prefix else name
    hits = []
    for path, comp in comps.items():
        dotted = ".".join(path)
        if full.startswith(dotted + ".") and full[len(dotted) + 1:] in descriptions[comp].variables:
            hits.append((comp, full[len(dotted) + 1:], 1.0, 0.0))
    if owner == () and name in signals:
        hits += [(t.component, t.variable, t.factor, t.offset) for t in signals[name].targets]
    return hits
