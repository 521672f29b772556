"""One plant FMU instance (FMI 2.0 or 3.0) stepped through fmpy with pre-built ctypes buffers.

fmpy's `FMU2Slave`/`FMU3Slave` do the slow, once-only work (unzip, load, instantiate,
initialise); the hot loop calls the shared library's SetReal/DoStep/GetReal directly with arrays
built once, which is what makes a 0.1 s communication step cost a few microseconds.
"""

from __future__ import annotations

import ctypes
import math
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from contracts.plant import INPUTS, OUTPUTS, PlantFmuInfo, check_plant_fmu


class FmuError(RuntimeError):
    """An FMI call failed; the message carries what the FMU logged."""


@dataclass
class UnzippedFmu:
    """An FMU extracted once, shared by all its instances in a process."""

    info: PlantFmuInfo
    directory: str
    model_description: object

    @classmethod
    def open(cls, path: str) -> UnzippedFmu:
        from fmpy import extract, read_model_description

        info = check_plant_fmu(path)
        directory = extract(path, unzipdir=tempfile.mkdtemp(prefix="usvcosim-plant-"))
        return cls(info, directory, read_model_description(path, validate=False))

    def close(self) -> None:
        shutil.rmtree(self.directory, ignore_errors=True)


class PlantFmu:
    """A single vessel's FMU instance: `step(throttle, nozzle, h)` then read `outputs`.

    `outputs` is a ctypes double array in the order `output_names` (the interface outputs, then the
    optional outputs the FMU offers); it is overwritten by every step.
    """

    def __init__(self, fmu: UnzippedFmu, instance_name: str, parameters: Mapping[str, float],
                 start_time: float = 0.0):
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave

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
        self._parameters = dict(parameters)
        self._by_name = by_name
        self._start_time = start_time
        self.v2 = fmu.info.fmi_version == "2.0"
        kwargs = dict(guid=md.guid, unzipDirectory=fmu.directory,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance_name)
        if self.v2:
            from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
            from fmpy.logging import addLoggerProxy

            self._slave = FMU2Slave(**kwargs)
            self._callbacks = fmi2CallbackFunctions()
            self._logger = fmi2CallbackLoggerTYPE(self._log2)
            self._callbacks.logger = self._logger
            addLoggerProxy(ctypes.byref(self._callbacks))
            self._slave.instantiate(callbacks=self._callbacks)
        else:
            self._slave = FMU3Slave(**kwargs)
            self._slave.instantiate(logMessage=self._log3)
        try:
            self._initialise(parameters, by_name, start_time)
        except Exception:
            self.close()
            raise
        lib = self._slave.dll
        self._component = self._slave.component
        prefix = "fmi2" if self.v2 else "fmi3"
        self._set = getattr(lib, f"{prefix}SetReal" if self.v2 else "fmi3SetFloat64")
        self._get = getattr(lib, f"{prefix}GetReal" if self.v2 else "fmi3GetFloat64")
        self._do_step = getattr(lib, f"{prefix}DoStep")
        refs = {n: by_name[n].valueReference for n in (*INPUTS, *self.output_names)}
        self._in_vr = (ctypes.c_uint * len(INPUTS))(*(refs[n] for n in INPUTS))
        self._in_val = (ctypes.c_double * len(INPUTS))()
        self._out_vr = (ctypes.c_uint * len(self.output_names))(*(refs[n] for n in self.output_names))
        self.outputs = (ctypes.c_double * len(self.output_names))()
        self._n_in = ctypes.c_size_t(len(INPUTS))
        self._n_out = ctypes.c_size_t(len(self.output_names))
        if not self.v2:
            self._flags = [ctypes.c_bool() for _ in range(3)]
            self._last = ctypes.c_double()
        self._read_outputs()

    # --- logging -----------------------------------------------------------------------------------
    def _log2(self, env, instance_name, status, category, message):  # noqa: ARG002 (ctypes callback)
        self.log.append(f"[{status}] {message.decode(errors='replace')}")

    def _log3(self, env, status, category, message):  # noqa: ARG002
        self.log.append(f"[{status}] {message.decode(errors='replace')}")

    def _fail(self, what: str, since: int | None = None) -> FmuError:
        """An FmuError quoting the first message the FMU logged since log position `since`."""
        new = self.log[since:] if since is not None else self.log[-1:]
        detail = new[0] if new else "no message logged"
        return FmuError(f"{self.instance_name}: {what} failed: {detail}")

    # --- set-up ------------------------------------------------------------------------------------
    def _initialise(self, parameters: Mapping[str, float], by_name: dict, start_time: float) -> None:
        s = self._slave
        mark = len(self.log)
        vrs = [by_name[n].valueReference for n in parameters]
        vals = [float(v) for v in parameters.values()]
        try:
            if self.v2:
                s.setupExperiment(startTime=start_time)
                if vrs:
                    s.setReal(vrs, vals)
                s.enterInitializationMode()
                s.exitInitializationMode()
            else:
                if vrs:
                    s.setFloat64(vrs, vals)
                s.enterInitializationMode(startTime=start_time)
                s.exitInitializationMode()
        except Exception as exc:
            raise self._fail("initialisation", mark) from exc

    # --- hot path ----------------------------------------------------------------------------------
    def step(self, throttle: float, nozzle: float, h: float) -> ctypes.Array:
        """Set both demands, advance h seconds, read the outputs. Raises FmuError on an FMU error."""
        self._in_val[0] = throttle
        self._in_val[1] = nozzle
        if self.v2:
            if self._set(self._component, self._in_vr, self._n_in, self._in_val) > 1:
                raise self._fail("SetReal")
            if self._do_step(self._component, ctypes.c_double(self._time), ctypes.c_double(h), 1) > 1:
                raise self._fail("DoStep")
        else:
            if self._set(self._component, self._in_vr, self._n_in, self._in_val, self._n_in) > 1:
                raise self._fail("SetFloat64")
            f = self._flags
            if self._do_step(self._component, ctypes.c_double(self._time), ctypes.c_double(h), True,
                             ctypes.byref(f[0]), ctypes.byref(f[1]), ctypes.byref(f[2]),
                             ctypes.byref(self._last)) > 1:
                raise self._fail("DoStep")
        self._time += h
        self._read_outputs()
        return self.outputs

    def _read_outputs(self) -> None:
        if self.v2:
            status = self._get(self._component, self._out_vr, self._n_out, self.outputs)
        else:
            status = self._get(self._component, self._out_vr, self._n_out, self.outputs, self._n_out)
        if status > 1:
            raise self._fail("GetReal")

    def reset(self) -> None:
        """fmi2Reset/fmi3Reset, then initialise again with the same parameters."""
        if self._slave.reset() > 1:
            raise self._fail("Reset")
        self._initialise(self._parameters, self._by_name, self._start_time)
        self._time = self._start_time
        self._read_outputs()

    def output_dict(self) -> dict[str, float]:
        return dict(zip(self.output_names, self.outputs, strict=True))

    def close(self) -> None:
        s, self._slave = getattr(self, "_slave", None), None
        if s is not None:
            try:
                s.terminate()
            except Exception:  # already in error state: freeing is what matters
                pass
            s.freeInstance()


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


def simulate(fmu_path: str, inputs: Sequence[tuple[float, float]], h: float,
             parameters: Mapping[str, float] | None = None) -> list[dict[str, float]]:
    """Run one instance over a list of (throttle, nozzle) demands; returns outputs after each step."""
    fmu = UnzippedFmu.open(fmu_path)
    plant = PlantFmu(fmu, "sim", parameters or {})
    try:
        rows = [plant.output_dict()]
        for throttle, nozzle in inputs:
            plant.step(throttle, nozzle, h)
            rows.append(plant.output_dict())
        return rows
    finally:
        plant.close()
        fmu.close()
