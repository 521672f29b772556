"""A fixed-step co-simulation master for a plant of several FMUs (an SSP flattened by fmus.ssp).

Every communication step h is `substeps` steps of h / substeps of every component. At each, the master
sets each component's inputs from the outputs of the components it is connected to (with each connection's
conversion) and from the system's inputs, then steps it:

* **Jacobi** (the default): every component's inputs from the outputs of the step before, then all step -
  the order does not matter and a loop between components (the jets' forces depend on the surge speed the
  hull gives them) is broken by one step's lag: a first-order coupling error in h / substeps.
* **Gauss-Seidel**: the components one after another in `order`, each on the outputs of those that stepped
  before it in this step (of the step before for the others).

Initialisation: every component is instantiated and initialised with its start values (the SSP's parameter
bindings, then the scenario's, which take precedence), then the connections are propagated as many times as
there are components (inputs set, outputs read), so that the outputs at the start time agree with the inputs
they depend on, as libcosim's fixed-step algorithm initialises.

The system's outputs are its output connectors' sources (value = factor x the component's + offset),
refreshed after every communication step.
"""

from __future__ import annotations

import shutil
import tempfile
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from usvcosim.fmus.instance import FmuError, FmuInstance, UnzippedFmu, open_instance
from usvcosim.fmus.ssp import FlatSystem, read_ssp


@dataclass
class UnzippedSsp:
    """An SSP read, checked and extracted once (each component FMU unzipped), shared by all its systems in a
    process."""

    flat: FlatSystem
    directory: str
    fmus: dict[str, UnzippedFmu]

    @classmethod
    def open(cls, path: str, temp_dir: str | None = None) -> UnzippedSsp:
        flat = read_ssp(path)
        directory = tempfile.mkdtemp(prefix="usvcosim-ssp-", dir=temp_dir)
        fmus: dict[str, UnzippedFmu] = {}
        try:
            with zipfile.ZipFile(path) as z:
                for comp, member in flat.components.items():
                    local = Path(directory) / f"{comp}.fmu"
                    local.write_bytes(z.read(member))
                    fmus[comp] = UnzippedFmu.open(str(local), temp_dir=directory)
        except Exception:
            shutil.rmtree(directory, ignore_errors=True)
            raise
        return cls(flat, directory, fmus)

    def close(self) -> None:
        shutil.rmtree(self.directory, ignore_errors=True)


class System:
    """One instance of an SSP's system: write `inputs` (in the order `input_names`, system input connectors),
    `step(h)`, read `outputs` (in the order `output_names`: system output connectors, or a component's
    variable as `component.variable`).

    `start_values`: system parameter connectors (each sets the variables it is connected to) or
    `component.variable`, over the SSP's own parameter bindings."""

    def __init__(self, ssp: UnzippedSsp, instance_name: str, start_values: Mapping[str, float],
                 inputs: Sequence[str], outputs: Sequence[str], substeps: int = 1, algorithm: str = "jacobi",
                 order: Sequence[str] = ()):
        flat = ssp.flat
        self.flat, self.instance_name = flat, instance_name
        self.input_names, self.output_names = tuple(inputs), tuple(outputs)
        self.substeps = int(substeps)
        self.jacobi = algorithm == "jacobi"
        names = list(flat.components)
        if order:
            unknown = sorted(set(order) - set(names))
            if unknown:
                raise FmuError(f"{flat.path}: order names no component {', '.join(unknown)} (they are "
                               f"{', '.join(names)})")
            names = list(order) + [n for n in names if n not in order]
        starts: dict[str, dict[str, Any]] = {c: dict(flat.start_values.get(c, {})) for c in names}
        for name, value in start_values.items():
            for comp, var, f, o in self._targets(name):
                starts[comp][var] = f * float(value) + o
        # what each component reads and writes
        comp_inputs: dict[str, list[str]] = {c: [] for c in names}
        comp_outputs: dict[str, list[str]] = {c: [] for c in names}

        def slot(table: dict[str, list[str]], comp: str, var: str) -> int:
            if var not in table[comp]:
                table[comp].append(var)
            return table[comp].index(var)

        feeds: list[tuple[str, int, str, int, float, float]] = []  # dst comp, dst slot, src comp, src slot, f, o
        for link in flat.links:
            feeds.append((link.target[0], slot(comp_inputs, *link.target), link.source[0],
                          slot(comp_outputs, *link.source), link.factor, link.offset))
        sys_feeds: list[tuple[str, int, int, float, float]] = []  # dst comp, dst slot, system input index, f, o
        for i, name in enumerate(self.input_names):
            signal = flat.signals.get(name)
            if signal is None or signal.kind != "input":
                raise FmuError(f"{flat.path}: {name!r} is not an input connector of the system")
            for t in signal.targets:
                sys_feeds.append((t.component, slot(comp_inputs, t.component, t.variable), i, t.factor, t.offset))
        reads: list[tuple[str, int, float, float]] = []  # per output: src comp, src slot, f, o
        for name in self.output_names:
            signal = flat.signals.get(name)
            if signal is not None and signal.source is not None:
                s = signal.source
                reads.append((s.component, slot(comp_outputs, s.component, s.variable), s.factor, s.offset))
            elif (hit := flat.variable(name)) is not None:
                reads.append((hit[0], slot(comp_outputs, hit[0], hit[1].name), 1.0, 0.0))
            else:
                raise FmuError(f"{flat.path}: {name!r} is neither an output connector nor a component's variable")
        self.components: dict[str, FmuInstance] = {}
        try:
            for comp in names:
                self.components[comp] = open_instance(ssp.fmus[comp], f"{instance_name}.{comp}", starts[comp],
                                                      comp_inputs[comp], comp_outputs[comp])
        except Exception:
            self.close()
            raise
        inst = self.components
        # the hot loop's plans: per component, (its inputs array, [(slot, source outputs array, source slot,
        # factor, offset)], [(slot, system input index, factor, offset)])
        self._plan = [(inst[c], inst[c].inputs,
                       [(d, inst[s].outputs, j, f, o) for dc, d, s, j, f, o in feeds if dc == c],
                       [(d, i, f, o) for dc, d, i, f, o in sys_feeds if dc == c]) for c in names]
        self._reads = [(inst[c].outputs, j, f, o) for c, j, f, o in reads]
        self.inputs: list[float] = [self._start_of(name, starts) for name in self.input_names]
        self.outputs: list[float] = [0.0] * len(self.output_names)
        for _ in range(len(names)):  # propagate the initial values (libcosim's initialisation)
            self._transfer_all()
            for c in inst.values():
                c.set_inputs()
                c.get_outputs()
        self._transfer_all()
        self._read()

    def _targets(self, name: str) -> list[tuple[str, str, float, float]]:
        signal = self.flat.signals.get(name)
        if signal is not None and signal.kind in ("parameter", "input", "structuralParameter"):
            return [(t.component, t.variable, t.factor, t.offset) for t in signal.targets]
        hit = self.flat.variable(name)
        if hit is None:
            raise FmuError(f"{self.flat.path}: no parameter connector or component variable {name!r}")
        return [(hit[0], hit[1].name, 1.0, 0.0)]

    def _start_of(self, name: str, starts: dict[str, dict[str, Any]]) -> float:
        """A system input's value before it is first set: its first target's start value, back through the
        connection's conversion."""
        targets = self.flat.signals[name].targets
        if not targets:
            return 0.0
        t = targets[0]
        value = starts[t.component].get(t.variable, self.flat.descriptions[t.component].variables[t.variable].start)
        return ((float(value) - t.offset) / t.factor) if value is not None else 0.0

    def _transfer(self, plan: tuple[Any, Any, list, list]) -> None:
        _, arr, feeds, sys_feeds = plan
        for d, src, j, f, o in feeds:
            arr[d] = f * src[j] + o
        ins = self.inputs
        for d, i, f, o in sys_feeds:
            arr[d] = f * ins[i] + o

    def _transfer_all(self) -> None:
        for plan in self._plan:
            self._transfer(plan)

    def _read(self) -> None:
        out = self.outputs
        for k, (src, j, f, o) in enumerate(self._reads):
            out[k] = f * src[j] + o

    def step(self, h: float) -> list[float]:
        """Advance h seconds (`substeps` steps of every component); returns `outputs`."""
        hs = h / self.substeps
        for _ in range(self.substeps):
            if self.jacobi:
                self._transfer_all()
                for plan in self._plan:
                    plan[0].step(hs)
            else:
                for plan in self._plan:
                    self._transfer(plan)
                    plan[0].step(hs)
        self._read()
        return self.outputs

    def output_dict(self) -> dict[str, float]:
        return dict(zip(self.output_names, self.outputs, strict=True))

    def close(self) -> None:
        for c in self.components.values():
            c.close()
        self.components = {}
