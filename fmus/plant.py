"""A plant file (an FMU, or an SSP of several) behind the plant interface (contracts.plant): each interface
signal bound to one of its variables with the conversion its units or the scenario's mapping give
(`bind`, every mismatch named by key path), the file checked as the plant will use it (`check_plant`), and
one vessel's instance stepped in the bus's units (`VesselPlant`).
"""

from __future__ import annotations

import math
import tempfile
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from usvcosim.contracts.plant import (
    BY_NAME,
    OPTIONAL_OUTPUTS,
    OUTPUTS,
    PARAMETERS,
    REAL_TYPES,
    REFERENCE_ONE_OF,
    REQUIRED,
    Binding,
    Level,
    PlantFmuInfo,
    PlantInterfaceError,
)
from usvcosim.fmus.inspect import FmuDescription, describe_fmu
from usvcosim.fmus.instance import FmuError, FmuInstance, UnzippedFmu, binary_path, open_instance
from usvcosim.fmus.ssd import SspError
from usvcosim.fmus.ssp import FlatSystem, read_ssp
from usvcosim.fmus.system import System, UnzippedSsp
from usvcosim.fmus.units import NAMED, ConversionError, Unit, agrees, conversion

if TYPE_CHECKING:
    from usvcosim.contracts.scenario import PlantModelSettings, PlantSignal


def is_ssp(path: str | Path) -> bool:
    return str(path).endswith(".ssp")


# --- what a plant file offers, as the interface sees it ----------------------------------------------------
@dataclass(frozen=True)
class Offer:
    """One variable of a plant file as the interface may use it: its causality (an SSP's connector kind), type,
    unit, and whether a value may be given before the start."""

    name: str
    causality: str
    type: str
    unit: Unit | None
    unit_name: str | None
    settable: bool


def offers(path: str) -> tuple[dict[str, Offer], Any]:
    """Every variable of an FMU, or every connector of an SSP and each of its components' variables as
    `component.variable`; and the description read (FmuDescription or FlatSystem)."""
    if is_ssp(path):
        flat = read_ssp(path)
        out: dict[str, Offer] = {}
        for comp, d in flat.descriptions.items():
            linked = {lk.target for lk in flat.links}
            for v in d.variables.values():
                settable = v.settable_before_start and (comp, v.name) not in linked
                out[f"{comp}.{v.name}"] = Offer(f"{comp}.{v.name}", v.causality, v.type, v.unit, v.unit_name, settable)
        for s in flat.signals.values():
            causality = {"calculatedParameter": "output", "local": "output"}.get(s.kind, s.kind)
            out[s.name] = Offer(s.name, causality, "Real", s.unit, s.unit_name, s.kind in ("parameter", "input"))
        return out, flat
    d = describe_fmu(path)
    return {v.name: Offer(v.name, v.causality, v.type, v.unit, v.unit_name, v.settable_before_start)
            for v in d.variables.values()}, d


def _same_unit(a: Unit, b: Unit) -> bool:
    return a.same_dimension(b) and agrees((a.factor, a.offset), (b.factor, b.offset))


def _wanted(causality: str) -> set[str]:
    return {"input": {"input"}, "output": {"output", "local"}, "parameter": {"parameter", "input"}}[causality]


def bind_signal(name: str, signal: PlantSignal, offer: Offer | None, key: str, mapped: bool) -> tuple[Binding | None,
                                                                                                   list[str]]:
    """One interface signal against the variable it maps to: its binding, or the problems (by key path)."""
    want = BY_NAME[name]
    if offer is None:
        hint = "" if mapped else f" (map it: {key} = \"<variable>\")"
        return None, [f"{key}: no variable {signal.variable!r} ({want.causality}, Real, {want.unit}: "
                      f"{want.description}){hint}"]
    problems = []
    if offer.causality not in _wanted(want.causality):
        problems.append(f"{key}: {signal.variable!r} is {offer.causality}, the interface needs {want.causality}")
    elif want.causality == "parameter" and not offer.settable:
        problems.append(f"{key}: {signal.variable!r} cannot be given a value before the start (a parameter, an "
                        "input or a variable with an exact start value is needed)")
    if offer.type not in REAL_TYPES:
        problems.append(f"{key}: {signal.variable!r} is {offer.type}, the interface needs Real")
    bus = NAMED[want.unit]
    declared = offer.unit
    if signal.unit is not None:
        given = NAMED.get(signal.unit)
        if given is None:
            problems.append(f"{key}.unit: {signal.unit!r} is not a unit usvcosim knows ({', '.join(sorted(NAMED))}); "
                            "give scale and offset instead")
        elif declared is not None and not _same_unit(declared, given):
            problems.append(f"{key}.unit: {signal.variable!r} is declared in {offer.unit_name}, not {signal.unit}")
        declared = declared or given
    explicit = signal.scale is not None or signal.offset is not None
    scale, offset = (signal.scale if signal.scale is not None else 1.0), (signal.offset or 0.0)
    if declared is not None and declared.same_dimension(bus):
        derived = conversion(bus, declared)
        if not explicit:
            scale, offset = derived
        elif not agrees((scale, offset), derived):
            problems.append(f"{key}: {signal.variable!r} is in {offer.unit_name or signal.unit}: scale and offset "
                            f"must be {derived[0]:.9g} and {derived[1]:.9g} for {want.unit} (or leave them out)")
    elif declared is not None and not explicit:
        try:
            conversion(bus, declared)
        except ConversionError as exc:
            problems.append(f"{key}: {signal.variable!r} is in {offer.unit_name or signal.unit}: {exc}; give scale "
                            "and offset to convert it yourself")
    return (Binding(signal.variable, float(scale), float(offset)) if not problems else None), problems


def bind(settings: PlantModelSettings, available: Mapping[str, Offer], key: str = "plant"
         ) -> tuple[dict[str, Binding], list[str]]:
    """Every interface signal of the settings' level bound to the plant's variables (the optional outputs it
    has, and for the reference level `heading_ref` and/or `yaw_rate_ref`), or every problem by key path."""
    level = settings.interface
    required = list(REQUIRED[level])
    optional = list(OPTIONAL_OUTPUTS) + (list(REFERENCE_ONE_OF) if level == "reference" else [])
    bindings: dict[str, Binding] = {}
    problems: list[str] = []
    for name in required + optional:
        signal = settings.signal(name)
        mapped = name in settings.variables
        offer = available.get(signal.variable)
        if offer is None and name in optional and not mapped:
            continue
        b, p = bind_signal(name, signal, offer, f"{key}.variables.{name}", mapped)
        problems += p
        if b is not None:
            bindings[name] = b
    if level == "reference" and not any(n in bindings for n in REFERENCE_ONE_OF) and not problems:
        problems.append(f"{key}.variables: a reference-level plant takes heading_ref or yaw_rate_ref (or both): "
                        "map one to the plant's heading or yaw-rate reference input")
    if any(": no variable " in p for p in problems):
        by = {c: sorted(n for n, o in available.items() if o.causality in _wanted(c)) for c in ("input", "output")}
        problems.append(f"{key}.variables: the plant's inputs are {', '.join(by['input']) or 'none'}; its outputs "
                        f"{', '.join(by['output']) or 'none'}")
    unused = sorted(set(settings.variables) - set(required) - set(optional))
    for name in unused:
        problems.append(f"{key}.variables.{name}: not a signal of the {level} level (plant.interface = {level!r})")
    return bindings, problems


# --- checks before anything starts -----------------------------------------------------------------------
def check_plant(path: str, settings: PlantModelSettings, key: str = "plant",
                parameters: Mapping[str, float] | None = None) -> PlantFmuInfo:
    """Check a plant file the way the plant will use it: its variables against the interface at the settings'
    level (every mismatch named by key path), fmpy's validation of each FMU, the binary for this platform,
    then one instance loaded, initialised with `parameters` and stepped once. Raises PlantInterfaceError."""
    try:
        available, described = offers(path)
    except SspError as exc:
        raise PlantInterfaceError(path, exc.problems) from None
    bindings, problems = bind(settings, available, key)
    name_of = described.name if isinstance(described, FlatSystem) else described.model_name
    params = dict(settings.parameters) if parameters is None else dict(parameters)
    for name in params:
        offer = available.get(name)
        if offer is None:
            problems.append(f"{key}.parameters.{name}: {name_of} has no variable {name!r}")
        elif not offer.settable:
            problems.append(f"{key}.parameters.{name}: {name!r} ({offer.causality}) cannot be given a value")
    if problems:
        raise PlantInterfaceError(path, problems)
    fmus = [(c, d) for c, d in described.descriptions.items()] if isinstance(described, FlatSystem) \
        else [("", described)]
    with tempfile.TemporaryDirectory(prefix="usvcosim-check-") as tmp:
        for comp, d in fmus:
            local = d.path
            if isinstance(described, FlatSystem):
                local = str(Path(tmp) / f"{comp}.fmu")
                with zipfile.ZipFile(path) as z:
                    Path(local).write_bytes(z.read(described.components[comp]))
            _validate(local, d, f"component {comp!r}: " if comp else "")
        info = plant_info(path, described, settings.interface, bindings)
        plant = None
        try:
            file = PlantFile.open(path, temp_dir=tmp)
            try:
                plant = VesselPlant(file, "check", settings, info, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), params)
                plant.step(0.1)
            finally:
                if plant is not None:
                    plant.close()
                file.close()
        except FmuError as exc:
            raise PlantInterfaceError(path, [str(exc)]) from None
        except (SspError, PlantInterfaceError):
            raise
        except Exception as exc:
            raise PlantInterfaceError(path, [f"its binary for this platform does not load: {exc}"]) from None
    return info


def _validate(local: str, d: FmuDescription, what: str) -> None:
    try:
        from fmpy.validation import validate_fmu

        problems = validate_fmu(local)
    except Exception as exc:
        problems = [f"fmpy cannot validate it: {exc}"]
    if problems:
        raise PlantInterfaceError(d.path, [f"{what}fmpy validate: {p}" for p in problems])
    binary = binary_path(d)
    with zipfile.ZipFile(local) as z:
        if binary not in z.namelist():
            have = sorted(n for n in z.namelist() if n.startswith("binaries/") and not n.endswith("/"))
            raise PlantInterfaceError(d.path, [f"{what}no binary for this platform: {binary} is missing (model "
                                               f"identifier {d.model_identifier!r}; the FMU has "
                                               f"{', '.join(have) or 'none'})"])


def plant_info(path: str, described: FmuDescription | FlatSystem, level: Level, bindings: Mapping[str, Binding]
               ) -> PlantFmuInfo:
    if isinstance(described, FlatSystem):
        return PlantFmuInfo(path=path, fmi_version=described.fmi_versions, model_identifier=described.name,
                            model_name=described.name, level=level, bindings=tuple(bindings.items()), kind="ssp",
                            components=tuple(described.components))
    return PlantFmuInfo(path=path, fmi_version=described.fmi_version, model_identifier=described.model_identifier,
                        model_name=described.model_name, level=level, bindings=tuple(bindings.items()))


def describe_plant(path: str, settings: PlantModelSettings, key: str = "plant") -> PlantFmuInfo:
    """The bindings of a plant file at the settings' level, without loading it (a service process, after the
    runner's check_plant). Raises PlantInterfaceError."""
    try:
        available, described = offers(path)
    except SspError as exc:
        raise PlantInterfaceError(path, exc.problems) from None
    bindings, problems = bind(settings, available, key)
    if problems:
        raise PlantInterfaceError(path, problems)
    return plant_info(path, described, settings.interface, bindings)


def levels_met(path: str) -> dict[str, list[str]]:
    """For `validate-fmu`: which interface levels the file meets with its own variable names, and what each
    lacks otherwise."""
    from usvcosim.contracts.scenario import PlantModelSettings

    available, _ = offers(path)
    out = {}
    for level in ("actuator", "reference"):
        _, problems = bind(PlantModelSettings(interface=level), available)
        out[level] = problems
    return out


# --- one vessel's plant --------------------------------------------------------------------------------------
@dataclass
class PlantFile:
    """A plant file opened once per process: an FMU unzipped, or an SSP read and its FMUs unzipped."""

    path: str
    fmu: UnzippedFmu | None = None
    ssp: UnzippedSsp | None = None

    @classmethod
    def open(cls, path: str, temp_dir: str | None = None) -> PlantFile:
        if is_ssp(path):
            return cls(path, ssp=UnzippedSsp.open(path, temp_dir))
        return cls(path, fmu=UnzippedFmu.open(path, temp_dir))

    def has(self, name: str) -> bool:
        if self.ssp is not None:
            s = self.ssp.flat.signals.get(name)
            return (s is not None and s.kind == "parameter") or self.ssp.flat.variable(name) is not None
        return self.fmu is not None and name in self.fmu.description.variables

    def instantiate(self, name: str, start_values: Mapping[str, float], inputs: list[str], outputs: list[str],
                    settings: PlantModelSettings) -> FmuInstance | System:
        if self.ssp is not None:
            return System(self.ssp, name, start_values, inputs, outputs, settings.substeps, settings.algorithm,
                          settings.order)
        assert self.fmu is not None
        return open_instance(self.fmu, name, start_values, inputs, outputs)

    def close(self) -> None:
        for f in (self.fmu, self.ssp):
            if f is not None:
                f.close()


class VesselPlant:
    """One vessel's plant instance, in the bus's units: `step(h)` after writing `commands` (the level's inputs in
    the order `input_signals`), then `state()` (north, east, heading, surge, sway, yaw rate) and `optional()`.

    `initial` is the vessel's initial state (north, east, heading, surge, sway, yaw rate), set through the
    `*_0` bindings; `parameters` are set as given (the plant's own names)."""

    def __init__(self, file: PlantFile, name: str, settings: PlantModelSettings, info: PlantFmuInfo,
                 initial: tuple[float, ...], parameters: Mapping[str, float]):
        b = dict(info.bindings)
        self.level = info.level
        self.input_signals = tuple(n for n in b if BY_NAME[n].causality == "input")
        self.optional_signals = tuple(n for n in OPTIONAL_OUTPUTS if n in b)
        start: dict[str, float] = {}
        for signal, value in zip(PARAMETERS, initial, strict=True):
            binding = b[signal]
            start[binding.variable] = binding.scale * value + binding.offset
        bad = [k for k, v in start.items() if not math.isfinite(v)]
        if bad:
            raise ValueError(f"non-finite initial value(s): {', '.join(bad)}")
        start.update(parameters)
        outputs = [b[n].variable for n in (*OUTPUTS, *self.optional_signals)]
        self.sim = file.instantiate(name, start, [b[n].variable for n in self.input_signals], outputs, settings)
        self.commands: list[float] = [self.neutral(n, settings, initial) for n in self.input_signals]
        self._in = [None if b[n].identity else (b[n].scale, b[n].offset) for n in self.input_signals]
        self._out = [None if b[n].identity else (b[n].scale, b[n].offset) for n in (*OUTPUTS, *self.optional_signals)]
        self.identity = all(c is None for c in (*self._in, *self._out))
        self._n_state = len(OUTPUTS)

    @staticmethod
    def neutral(name: str, settings: PlantModelSettings, initial: tuple[float, ...]) -> float:
        given = settings.signal(name).neutral
        if given is not None:
            return given
        default = BY_NAME[name].neutral
        if default is not None:
            return default
        return {"surge_ref": initial[3], "heading_ref": initial[2]}.get(name, 0.0)

    def step(self, h: float) -> None:
        """Apply `commands` over h seconds."""
        sim, cmds = self.sim, self.commands
        if self.identity:
            for i, v in enumerate(cmds):
                sim.inputs[i] = v
        else:
            for i, (v, c) in enumerate(zip(cmds, self._in, strict=True)):
                sim.inputs[i] = v if c is None else c[0] * v + c[1]
        sim.step(h)

    def values(self) -> list[float]:
        """The state outputs, then the optional ones, in the bus's units."""
        out = self.sim.outputs
        if self.identity:
            return list(out)
        return [v if c is None else (v - c[1]) / c[0] for v, c in zip(out, self._out, strict=True)]

    def state(self) -> tuple[float, ...]:
        return tuple(self.values()[: self._n_state])

    def optional(self) -> dict[str, float]:
        return dict(zip(self.optional_signals, self.values()[self._n_state:], strict=True))

    def close(self) -> None:
        self.sim.close()


def open_vessel_plant(path: str, name: str, settings: PlantModelSettings | None = None,
                      initial: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
                      parameters: Mapping[str, float] | None = None) -> tuple[PlantFile, VesselPlant]:
    """A plant file opened and one instance of it (for tools and tests; the plant service shares one file
    between its vessels)."""
    from usvcosim.contracts.scenario import PlantModelSettings

    settings = settings or PlantModelSettings()
    info = describe_plant(path, settings)
    file = PlantFile.open(path)
    try:
        return file, VesselPlant(file, name, settings, info, initial, parameters or {})
    except Exception:
        file.close()
        raise
