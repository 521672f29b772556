"""One FMU instance stepped through fmpy with pre-built ctypes buffers: one interface (`FmuInstance`), one
implementation per FMI version (`Fmi1Instance`, `Fmi2Instance`, `Fmi3Instance`), as FMPy keeps its versions.

fmpy's `FMU1Slave` / `FMU2Slave` / `FMU3Slave` do the slow, once-only work (load, instantiate, initialise);
the hot loop calls the shared library's set / doStep / get directly with arrays built once, which is what
makes a 0.1 s communication step cost a few microseconds. An instance reads and writes Real variables
(Float64 in FMI 3.0), the only type a vessel's plant interface carries.
"""

from __future__ import annotations

import ctypes
import shutil
import tempfile
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from usvcosim.fmus.inspect import FmuDescription, describe_fmu


class FmuError(RuntimeError):
    """An FMI call failed; the message carries what the FMU logged."""


#: The FMU variable types a start value may have, by the setter that takes them
_KINDS = {"Real": "real", "Float64": "real", "Float32": "real", "Integer": "int", "Int32": "int",
          "Enumeration": "int", "Boolean": "bool"}


@dataclass
class UnzippedFmu:
    """An FMU extracted once, shared by all its instances in a process."""

    description: FmuDescription
    directory: str

    @classmethod
    def open(cls, path: str, temp_dir: str | None = None) -> UnzippedFmu:
        from fmpy import extract

        description = describe_fmu(path)
        directory = extract(path, unzipdir=tempfile.mkdtemp(prefix="usvcosim-fmu-", dir=temp_dir))
        return cls(description, directory)

    @property
    def fmi_version(self) -> str:
        return self.description.fmi_version

    @property
    def path(self) -> str:
        return self.description.path

    def close(self) -> None:
        shutil.rmtree(self.directory, ignore_errors=True)


class FmuInstance(ABC):
    """One FMU instance: write `inputs` (in the order `input_names`), `step(h)`, read `outputs` (in the order
    `output_names`; ctypes double arrays, overwritten by every step). `start_values` are set before
    initialization (parameters, and start values of inputs and states)."""

    def __init__(self, fmu: UnzippedFmu, instance_name: str, start_values: Mapping[str, float],
                 inputs: Sequence[str], outputs: Sequence[str], start_time: float = 0.0):
        self.fmu = fmu
        self.instance_name = instance_name
        self.log: list[str] = []
        self.time = start_time
        variables = fmu.description.variables
        unknown = sorted({*start_values, *inputs, *outputs} - set(variables))
        if unknown:
            raise FmuError(f"{fmu.path}: no such FMU variable(s): {', '.join(unknown)}")
        self.input_names, self.output_names = tuple(inputs), tuple(outputs)
        md = fmu.description.model_description
        self._slave: Any = None
        self._instantiate(dict(guid=md.guid, unzipDirectory=fmu.directory,
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance_name))
        try:
            mark = len(self.log)
            typed: dict[str, tuple[list[int], list[Any]]] = {"real": ([], []), "int": ([], []), "bool": ([], [])}
            for n, value in start_values.items():
                kind = _KINDS.get(variables[n].type)
                if kind is None:
                    raise FmuError(f"{fmu.path}: {n} is of type {variables[n].type}: only Real, Integer and Boolean "
                                   "variables can be given a value")
                typed[kind][0].append(variables[n].value_reference)
                typed[kind][1].append(bool(value) if kind == "bool" else int(value) if kind == "int" else float(value))
            try:
                self._initialise(typed, start_time)
            except Exception as exc:
                raise self._fail("initialisation", mark) from exc
        except Exception:
            self.close()
            raise
        slave: Any = self._slave  # set by _instantiate (mypy sees the None it started as)
        self._component = slave.component
        self._in_vr = (ctypes.c_uint * len(inputs))(*(variables[n].value_reference for n in inputs))
        self.inputs = (ctypes.c_double * len(inputs))()
        self._out_vr = (ctypes.c_uint * len(outputs))(*(variables[n].value_reference for n in outputs))
        self.outputs = (ctypes.c_double * len(outputs))()
        self._n_in = ctypes.c_size_t(len(inputs))
        self._n_out = ctypes.c_size_t(len(outputs))
        self._bind(slave.dll, md.coSimulation.modelIdentifier)
        self.get_outputs()

    # --- one per FMI version -----------------------------------------------------------------------
    @abstractmethod
    def _instantiate(self, kwargs: dict[str, Any]) -> None:
        """Load the binary and instantiate (sets self._slave), with a logger that fills self.log."""

    @abstractmethod
    def _initialise(self, typed: dict[str, tuple[list[int], list[Any]]], start_time: float) -> None:
        """Set the start values (by kind: real, int, bool) and go through initialization."""

    def _set_start(self, typed: dict[str, tuple[list[int], list[Any]]], real: str, integer: str, boolean: str) -> None:
        for kind, setter in (("real", real), ("int", integer), ("bool", boolean)):
            vrs, values = typed[kind]
            if vrs:
                getattr(self._slave, setter)(vrs, values)

    @abstractmethod
    def _bind(self, lib: Any, model_identifier: str) -> None:
        """Look up the hot-path functions in the shared library."""

    @abstractmethod
    def _set_inputs(self) -> int:
        """Set self.inputs; returns the FMI status."""

    @abstractmethod
    def _do_step(self, h: float) -> int:
        """Advance from self.time by h; returns the FMI status."""

    @abstractmethod
    def _get_outputs(self) -> int:
        """Read into self.outputs; returns the FMI status."""

    # --- shared ------------------------------------------------------------------------------------
    def _log(self, status: int, message: bytes) -> None:
        self.log.append(f"[{status}] {message.decode(errors='replace')}")

    def _fail(self, what: str, since: int | None = None) -> FmuError:
        """An FmuError quoting the first message the FMU logged since log position `since`."""
        new = self.log[since:] if since is not None else self.log[-1:]
        detail = new[0] if new else "no message logged"
        return FmuError(f"{self.instance_name}: {what} failed: {detail}")

    def set_inputs(self) -> None:
        if self._n_in.value and self._set_inputs() > 1:
            raise self._fail("setting the inputs")

    def do_step(self, h: float) -> None:
        mark = len(self.log)
        if self._do_step(h) > 1:
            raise self._fail("doStep", mark)
        self.time += h

    def get_outputs(self) -> None:
        if self._n_out.value and self._get_outputs() > 1:
            raise self._fail("reading the outputs")

    def step(self, h: float) -> ctypes.Array:
        """Set the inputs, advance h seconds, read the outputs. Raises FmuError on an FMU error."""
        mark = len(self.log)
        if self._n_in.value and self._set_inputs() > 1:
            raise self._fail("setting the inputs", mark)
        if self._do_step(h) > 1:
            raise self._fail("doStep", mark)
        self.time += h
        if self._n_out.value and self._get_outputs() > 1:
            raise self._fail("reading the outputs", mark)
        return self.outputs

    def output_dict(self) -> dict[str, float]:
        return dict(zip(self.output_names, self.outputs, strict=True))

    def close(self) -> None:
        s, self._slave = self._slave, None
        if s is not None:
            try:
                s.terminate()
            except Exception:
                pass
            s.freeInstance()


#: FMI 1.0 and 2.0 log by instance name: fmpy's native logger proxy (which formats the variadic message)
#: holds one Python logger per process, so every instance shares one that files each message under its name.
_LOGS: dict[str, list[str]] = {}
_LOGGERS: dict[int, Any] = {}  # the ctypes callbacks, kept alive


def _logger(version: int) -> Any:
    if version not in _LOGGERS:
        if version == 1:
            from fmpy.fmi1 import fmi1CallbackLoggerTYPE as logger_type
        else:
            from fmpy.fmi2 import fmi2CallbackLoggerTYPE as logger_type

        def log(env: Any, name: bytes, status: int, category: bytes, message: bytes) -> None:
            key = name.decode(errors="replace") if name else ""
            _LOGS.setdefault(key, []).append(f"[{status}] {message.decode(errors='replace')}")

        _LOGGERS[version] = logger_type(log)
    return _LOGGERS[version]


class Fmi1Instance(FmuInstance):
    def _instantiate(self, kwargs: dict[str, Any]) -> None:
        from fmpy.fmi1 import FMU1Slave, defaultCallbacks, fmi1CallbackFunctions

        self.log = _LOGS[self.instance_name] = []
        self._slave = FMU1Slave(**kwargs)
        callbacks = fmi1CallbackFunctions()  # FMI 1.0 passes them by value: fmpy's allocators, our logger
        callbacks.logger = _logger(1)
        callbacks.allocateMemory = defaultCallbacks.allocateMemory
        callbacks.freeMemory = defaultCallbacks.freeMemory
        self._callbacks = callbacks
        self._slave.instantiate(functions=callbacks)

    def _initialise(self, typed: dict[str, tuple[list[int], list[Any]]], start_time: float) -> None:
        self._set_start(typed, "setReal", "setInteger", "setBoolean")
        self._slave.initialize(tStart=start_time)

    def _bind(self, lib: Any, model_identifier: str) -> None:
        # functions of our own (lib[name] is a fresh pointer; fmpy's cached ones return its own types)
        prefix = model_identifier + "_"
        self._set, self._step, self._get = (lib[prefix + "fmiSetReal"], lib[prefix + "fmiDoStep"],
                                            lib[prefix + "fmiGetReal"])
        real = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint), ctypes.c_size_t, ctypes.POINTER(ctypes.c_double)]
        self._set.argtypes, self._get.argtypes = real, real
        self._step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_char]
        for f in (self._set, self._step, self._get):
            f.restype = ctypes.c_int

    def _set_inputs(self) -> int:
        return self._set(self._component, self._in_vr, self._n_in, self.inputs)

    def _do_step(self, h: float) -> int:
        return self._step(self._component, ctypes.c_double(self.time), ctypes.c_double(h), ctypes.c_char(1))

    def _get_outputs(self) -> int:
        return self._get(self._component, self._out_vr, self._n_out, self.outputs)


class Fmi2Instance(FmuInstance):
    def _instantiate(self, kwargs: dict[str, Any]) -> None:
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions
        from fmpy.logging import addLoggerProxy

        self.log = _LOGS[self.instance_name] = []
        self._slave = FMU2Slave(**kwargs)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = _logger(2)
        addLoggerProxy(ctypes.byref(self._callbacks))
        self._slave.instantiate(callbacks=self._callbacks)

    def _initialise(self, typed: dict[str, tuple[list[int], list[Any]]], start_time: float) -> None:
        self._slave.setupExperiment(startTime=start_time)
        self._set_start(typed, "setReal", "setInteger", "setBoolean")
        self._slave.enterInitializationMode()
        self._slave.exitInitializationMode()

    def _bind(self, lib: Any, model_identifier: str) -> None:
        self._set, self._step, self._get = lib.fmi2SetReal, lib.fmi2DoStep, lib.fmi2GetReal

    def _set_inputs(self) -> int:
        return self._set(self._component, self._in_vr, self._n_in, self.inputs)

    def _do_step(self, h: float) -> int:
        return self._step(self._component, ctypes.c_double(self.time), ctypes.c_double(h), 1)

    def _get_outputs(self) -> int:
        return self._get(self._component, self._out_vr, self._n_out, self.outputs)


class Fmi3Instance(FmuInstance):
    def _instantiate(self, kwargs: dict[str, Any]) -> None:
        from fmpy.fmi3 import FMU3Slave

        self._slave = FMU3Slave(**kwargs)
        self._slave.instantiate(logMessage=lambda env, status, category, message: self._log(status, message))

    def _initialise(self, typed: dict[str, tuple[list[int], list[Any]]], start_time: float) -> None:
        self._set_start(typed, "setFloat64", "setInt32", "setBoolean")
        self._slave.enterInitializationMode(startTime=start_time)
        self._slave.exitInitializationMode()

    def _bind(self, lib: Any, model_identifier: str) -> None:
        self._set, self._step, self._get = lib.fmi3SetFloat64, lib.fmi3DoStep, lib.fmi3GetFloat64
        self._flags = [ctypes.c_bool() for _ in range(3)]
        self._last = ctypes.c_double()

    def _set_inputs(self) -> int:
        return self._set(self._component, self._in_vr, self._n_in, self.inputs, self._n_in)

    def _do_step(self, h: float) -> int:
        f = self._flags
        return self._step(self._component, ctypes.c_double(self.time), ctypes.c_double(h), True,
                          ctypes.byref(f[0]), ctypes.byref(f[1]), ctypes.byref(f[2]), ctypes.byref(self._last))

    def _get_outputs(self) -> int:
        return self._get(self._component, self._out_vr, self._n_out, self.outputs, self._n_out)


IMPLEMENTATIONS: dict[str, type[FmuInstance]] = {"1.0": Fmi1Instance, "2.0": Fmi2Instance, "3.0": Fmi3Instance}


def open_instance(fmu: UnzippedFmu, instance_name: str, start_values: Mapping[str, float],
                  inputs: Sequence[str], outputs: Sequence[str]) -> FmuInstance:
    """The implementation for the FMU's FMI version, instantiated and initialised."""
    cls = IMPLEMENTATIONS.get(fmu.fmi_version)
    if cls is None:
        raise FmuError(f"FMI {fmu.fmi_version} is not supported (FMI 1.0, 2.0 and 3.0 are)")
    return cls(fmu, instance_name, start_values, inputs, outputs)


def binary_path(description: FmuDescription) -> str:
    """Where in the archive this platform's binary must be (FMI 1.0 / 2.0: binaries/linux64, 3.0: the
    platform tuple)."""
    import sys

    import fmpy

    platform = fmpy.platform_tuple if description.fmi_version == "3.0" else fmpy.platform
    suffix = {"win32": ".dll", "darwin": ".dylib"}.get(sys.platform, ".so")
    return f"binaries/{platform}/{description.model_identifier}{suffix}"
