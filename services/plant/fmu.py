"""One plant FMU instance stepped through fmpy with pre-built ctypes buffers: one interface
(`PlantFmu`), one implementation per FMI version (`Fmi2Plant`, `Fmi3Plant`), as FMPy keeps its
versions (`_FMU2`, `_FMU3`).

fmpy's `FMU2Slave`/`FMU3Slave` do the slow, once-only work (load, instantiate, initialise); the hot
loop calls the shared library's set / doStep / get directly with arrays built once, which is what
makes a 0.1 s communication step cost a few microseconds.
"""

from __future__ import annotations

import ctypes
import math
import shutil
import tempfile
import zipfile
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from usvcosim.contracts.plant import INPUTS, OUTPUTS, PlantFmuInfo
from usvcosim.fmus.inspect import check_plant_fmu


class FmuError(RuntimeError):
    """An FMI call failed; the message carries what the FMU logged."""


@dataclass
class UnzippedFmu:
    """An FMU extracted once, shared by all its instances in a process."""

    info: PlantFmuInfo
    directory: str
    model_description: Any

    @classmethod
    def open(cls, path: str, temp_dir: str | None = None) -> UnzippedFmu:
        from fmpy import extract, read_model_description

        info = check_plant_fmu(path)
        directory = extract(path, unzipdir=tempfile.mkdtemp(prefix="usvcosim-plant-", dir=temp_dir))
        return cls(info, directory, read_model_description(path, validate=False))

    def close(self) -> None:
        shutil.rmtree(self.directory, ignore_errors=True)


class PlantFmu(ABC):
    """A single vessel's FMU instance: `step(throttle, nozzle, h)` then read `outputs`.

    `outputs` is a ctypes double array in the order `output_names` (the interface outputs, then the
    optional outputs the FMU offers); it is overwritten by every step.
    """

    def __init__(self, fmu: UnzippedFmu, instance_name: str, parameters: Mapping[str, float],
                 start_time: float = 0.0):
        self.fmu = fmu
        self.instance_name = instance_name
        self.log: list[str] = []
        self._time = start_time
        md = fmu.model_description
        by_name = {v.name: v for v in md.modelVariables}
        unknown = sorted(set(parameters) - set(by_name))
        if unknown:
            raise FmuError(f"{fmu.info.path}: no such FMU variable(s): {', '.join(unknown)}")
        extra = tuple(v.name for v in md.modelVariables if v.causality == "output"
                      and v.type in ("Real", "Float64") and v.name not in OUTPUTS)
        self.output_names: tuple[str, ...] = OUTPUTS + extra
        self._slave: Any = None
        self._instantiate(dict(guid=md.guid, unzipDirectory=fmu.directory,
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance_name))
        try:
            mark = len(self.log)
            try:
                self._initialise([by_name[n].valueReference for n in parameters],
                                 [float(v) for v in parameters.values()], start_time)
            except Exception as exc:
                raise self._fail("initialisation", mark) from exc
        except Exception:
            self.close()
            raise
        slave: Any = self._slave  # set by _instantiate (mypy sees the None it started as)
        self._component = slave.component
        refs = {n: by_name[n].valueReference for n in (*INPUTS, *self.output_names)}
        self._in_vr = (ctypes.c_uint * len(INPUTS))(*(refs[n] for n in INPUTS))
        self._in_val = (ctypes.c_double * len(INPUTS))()
        self._out_vr = (ctypes.c_uint * len(self.output_names))(*(refs[n] for n in self.output_names))
        self.outputs = (ctypes.c_double * len(self.output_names))()
        self._n_in = ctypes.c_size_t(len(INPUTS))
        self._n_out = ctypes.c_size_t(len(self.output_names))
        self._bind(slave.dll)
        self._read_outputs()

    # --- one per FMI version -----------------------------------------------------------------------
    @abstractmethod
    def _instantiate(self, kwargs: dict[str, Any]) -> None:
        """Load the binary and instantiate (sets self._slave), with a logger that fills self.log."""

    @abstractmethod
    def _initialise(self, vrs: list[int], values: list[float], start_time: float) -> None:
        """Set the parameters and go through initialisation mode."""

    @abstractmethod
    def _bind(self, lib: Any) -> None:
        """Look up the hot-path functions in the shared library."""

    @abstractmethod
    def _set_inputs(self) -> int:
        """Set self._in_val; returns the FMI status."""

    @abstractmethod
    def _do_step(self, h: float) -> int:
        """Advance from self._time by h; returns the FMI status."""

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

    def step(self, throttle: float, nozzle: float, h: float) -> ctypes.Array:
        """Set both demands, advance h seconds, read the outputs. Raises FmuError on an FMU error."""
        self._in_val[0] = throttle
        self._in_val[1] = nozzle
        mark = len(self.log)
        if self._set_inputs() > 1:
            raise self._fail("setting the inputs", mark)
        if self._do_step(h) > 1:
            raise self._fail("doStep", mark)
        self._time += h
        self._read_outputs()
        return self.outputs

    def _read_outputs(self) -> None:
        if self._get_outputs() > 1:
            raise self._fail("reading the outputs")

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


#: FMI 2.0 logs by instance name: fmpy's native logger proxy (which formats the variadic message) holds
#: one Python logger per process, so every instance shares one that files each message under its name.
_FMI2_LOGS: dict[str, list[str]] = {}
_FMI2_LOGGER: list[Any] = []  # the one ctypes callback, kept alive


def _fmi2_logger() -> Any:
    if not _FMI2_LOGGER:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE

        def log(env: Any, name: bytes, status: int, category: bytes, message: bytes) -> None:
            key = name.decode(errors="replace") if name else ""
            _FMI2_LOGS.setdefault(key, []).append(f"[{status}] {message.decode(errors='replace')}")

        _FMI2_LOGGER.append(fmi2CallbackLoggerTYPE(log))
    return _FMI2_LOGGER[0]


class Fmi2Plant(PlantFmu):
    def _instantiate(self, kwargs: dict[str, Any]) -> None:
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions
        from fmpy.logging import addLoggerProxy

        self.log = _FMI2_LOGS[self.instance_name] = []
        self._slave = FMU2Slave(**kwargs)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = _fmi2_logger()
        addLoggerProxy(ctypes.byref(self._callbacks))
        self._slave.instantiate(callbacks=self._callbacks)

    def _initialise(self, vrs: list[int], values: list[float], start_time: float) -> None:
        self._slave.setupExperiment(startTime=start_time)
        if vrs:
            self._slave.setReal(vrs, values)
        self._slave.enterInitializationMode()
        self._slave.exitInitializationMode()

    def _bind(self, lib: Any) -> None:
        self._set, self._step, self._get = lib.fmi2SetReal, lib.fmi2DoStep, lib.fmi2GetReal

    def _set_inputs(self) -> int:
        return self._set(self._component, self._in_vr, self._n_in, self._in_val)

    def _do_step(self, h: float) -> int:
        return self._step(self._component, ctypes.c_double(self._time), ctypes.c_double(h), 1)

    def _get_outputs(self) -> int:
        return self._get(self._component, self._out_vr, self._n_out, self.outputs)


class Fmi3Plant(PlantFmu):
    def _instantiate(self, kwargs: dict[str, Any]) -> None:
        from fmpy.fmi3 import FMU3Slave

        self._slave = FMU3Slave(**kwargs)
        self._slave.instantiate(logMessage=lambda env, status, category, message: self._log(status, message))

    def _initialise(self, vrs: list[int], values: list[float], start_time: float) -> None:
        if vrs:
            self._slave.setFloat64(vrs, values)
        self._slave.enterInitializationMode(startTime=start_time)
        self._slave.exitInitializationMode()

    def _bind(self, lib: Any) -> None:
        self._set, self._step, self._get = lib.fmi3SetFloat64, lib.fmi3DoStep, lib.fmi3GetFloat64
        self._flags = [ctypes.c_bool() for _ in range(3)]
        self._last = ctypes.c_double()

    def _set_inputs(self) -> int:
        return self._set(self._component, self._in_vr, self._n_in, self._in_val, self._n_in)

    def _do_step(self, h: float) -> int:
        f = self._flags
        return self._step(self._component, ctypes.c_double(self._time), ctypes.c_double(h), True,
                          ctypes.byref(f[0]), ctypes.byref(f[1]), ctypes.byref(f[2]), ctypes.byref(self._last))

    def _get_outputs(self) -> int:
        return self._get(self._component, self._out_vr, self._n_out, self.outputs, self._n_out)


IMPLEMENTATIONS: dict[str, type[PlantFmu]] = {"2.0": Fmi2Plant, "3.0": Fmi3Plant}


def open_plant(fmu: UnzippedFmu, instance_name: str, parameters: Mapping[str, float]) -> PlantFmu:
    """The implementation for the FMU's FMI version, instantiated and initialised."""
    cls = IMPLEMENTATIONS.get(fmu.info.fmi_version)
    if cls is None:
        raise FmuError(f"FMI {fmu.info.fmi_version} is not supported (FMI 2.0 and 3.0 are)")
    return cls(fmu, instance_name, parameters)


def initial_parameters(north_m: float, east_m: float, heading_rad: float, surge_mps: float,
                       sway_mps: float = 0.0, yaw_rate_rps: float = 0.0,
                       extra: Mapping[str, float] | None = None) -> dict[str, float]:
    """The interface's initial-state parameters (plus any model parameters the scenario sets)."""
    values = {"north_0": north_m, "east_0": east_m, "heading_0": heading_rad, "surge_0": surge_mps,
              "sway_0": sway_mps, "yaw_rate_0": yaw_rate_rps}
    values.update(extra or {})
    bad = [k for k, v in values.items() if not math.isfinite(float(v))]
    if bad:
        raise ValueError(f"non-finite initial value(s): {', '.join(bad)}")
    return values


def binary_path(info: PlantFmuInfo) -> str:
    """Where in the archive this platform's binary must be (FMI 2.0: binaries/linux64, 3.0: the tuple)."""
    import sys

    import fmpy

    platform = fmpy.platform if info.fmi_version == "2.0" else fmpy.platform_tuple
    suffix = {"win32": ".dll", "darwin": ".dylib"}.get(sys.platform, ".so")
    return f"binaries/{platform}/{info.model_identifier}{suffix}"


def check_loadable(path: str, parameters: Mapping[str, float] | None = None) -> PlantFmuInfo:
    """Check a plant FMU the way the plant will use it: its modelDescription against the plant
    interface and fmpy's validation, then its binary for this platform loaded, instantiated and
    initialised (with `parameters`, so an unknown name or a bad value is found here). Raises
    PlantInterfaceError naming what is wrong; nothing is left behind."""
    from usvcosim.contracts.plant import PlantInterfaceError

    info = check_plant_fmu(path)
    try:
        from fmpy.validation import validate_fmu

        problems = validate_fmu(path)
    except Exception as exc:
        problems = [f"fmpy cannot validate it: {exc}"]
    if problems:
        raise PlantInterfaceError(path, [f"fmpy validate: {p}" for p in problems])
    binary = binary_path(info)
    with zipfile.ZipFile(path) as z:
        if binary not in z.namelist():
            have = sorted(n for n in z.namelist() if n.startswith("binaries/") and not n.endswith("/"))
            raise PlantInterfaceError(path, [f"no binary for this platform: {binary} is missing (modelIdentifier "
                                             f"{info.model_identifier!r}; the FMU has {', '.join(have) or 'none'})"])
    with tempfile.TemporaryDirectory(prefix="usvcosim-check-") as tmp:
        fmu = UnzippedFmu.open(path, temp_dir=tmp)
        try:
            plant = open_plant(fmu, "check", dict(parameters or {}))
            plant.close()
        except FmuError as exc:
            raise PlantInterfaceError(path, [str(exc)]) from None
        except Exception as exc:
            raise PlantInterfaceError(path, [f"its binary for this platform does not load: {exc}"]) from None
        finally:
            fmu.close()
    return info
