"""Plant FMU step cost: set 2 inputs + doStep(0.1 s = 10 internal RK4 steps) + get 6 outputs.

Three ways on the same FMU in one process: fmpy's FMU2Slave/FMU3Slave methods, our pre-built ctypes
buffers (services.plant.fmu.PlantFmu, the plant service's hot path) and fmpy.simulate_fmu.
Prints µs per vessel per communication step and the ratio against the fmpy-method baseline.

    python benchmarks/bench_fmu_step.py [--steps 20000]
"""

from __future__ import annotations

import argparse
import time

from usvcosim.contracts.plant import INPUTS, OUTPUTS
from usvcosim.fmus.build import ensure_built
from usvcosim.services.plant.fmu import UnzippedFmu, open_plant


def bench_fmpy_methods(fmu: UnzippedFmu, steps: int) -> float:
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    md = fmu.model_description
    v2 = md.fmiVersion == "2.0"
    cls = FMU2Slave if v2 else FMU3Slave
    s = cls(guid=md.guid, unzipDirectory=fmu.directory, modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName="bench")
    s.instantiate()
    if v2:
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
    else:
        s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    refs = fmu.info.value_references
    vin = [refs[n] for n in INPUTS]
    vout = [refs[n] for n in OUTPUTS]
    setter = s.setReal if v2 else s.setFloat64
    getter = s.getReal if v2 else s.getFloat64
    t = 0.0
    t0 = time.perf_counter()
    for _ in range(steps):
        setter(vin, [0.6, 0.55])
        s.doStep(t, 0.1)
        getter(vout)
        t += 0.1
    dt = time.perf_counter() - t0
    s.terminate()
    s.freeInstance()
    return dt / steps * 1e6


def bench_prebuilt(fmu: UnzippedFmu, steps: int) -> float:
    plant = open_plant(fmu, "bench", {})
    t0 = time.perf_counter()
    for _ in range(steps):
        plant.step(0.6, 0.55, 0.1)
    dt = time.perf_counter() - t0
    plant.close()
    return dt / steps * 1e6


def bench_simulate_fmu(path: str, steps: int) -> float:
    from fmpy import simulate_fmu

    t0 = time.perf_counter()
    simulate_fmu(path, stop_time=steps * 0.1, step_size=0.1, output_interval=0.1,
                 start_values={"throttle": 0.6, "nozzle": 0.55}, output=list(OUTPUTS))
    return (time.perf_counter() - t0) / steps * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    args = parser.parse_args()
    print(f"{'FMU':32s} {'fmpy methods':>14s} {'pre-built ctypes':>17s} {'simulate_fmu':>13s}  (µs/step)")
    for version in (2, 3):
        path = str(ensure_built("odin-frigg-3dof", version))
        fmu = UnzippedFmu.open(path)
        try:
            base = bench_fmpy_methods(fmu, args.steps)
            fast = bench_prebuilt(fmu, args.steps)
            sim = bench_simulate_fmu(path, args.steps)
        finally:
            fmu.close()
        print(f"{'odin-frigg-3dof FMI ' + str(version):32s} {base:14.2f} {fast:17.2f} {sim:13.2f}")
        print(f"{'  ratio vs fmpy methods':32s} {1.0:14.2f} {fast / base:17.2f} {sim / base:13.2f}")
        print(f"  target <= 10 µs per vessel per step: {'met' if fast <= 10 else 'NOT met'} ({fast:.2f} µs)")


if __name__ == "__main__":
    main()
