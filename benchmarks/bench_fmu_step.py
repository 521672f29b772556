"""Plant step cost: set 2 inputs + doStep(0.1 s = 10 internal RK4 steps) + get 6 outputs.

Three ways on the same FMU in one process: fmpy's FMU2Slave/FMU3Slave methods, our pre-built ctypes
buffers (usvcosim.fmus.instance, the plant service's hot path) and fmpy.simulate_fmu; then the plant of two
FMUs (the built-in SSP odin-frigg-hull-jets: hull and jets, stepped by usvcosim.fmus.system's Jacobi master)
at 1, 2, 4 and 8 substeps, against the one-FMU plant in the same run, and its cost per substep.
Prints µs per vessel per communication step and the ratios.

    python benchmarks/bench_fmu_step.py [--steps 20000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

from usvcosim.contracts.plant import ACTUATOR_INPUTS, OUTPUTS
from usvcosim.fmus.build import ensure_built
from usvcosim.fmus.instance import UnzippedFmu, open_instance
from usvcosim.fmus.system import System, UnzippedSsp


def bench_fmpy_methods(fmu: UnzippedFmu, steps: int) -> float:
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    md = fmu.description.model_description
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
    refs = {n: v.value_reference for n, v in fmu.description.variables.items()}
    vin = [refs[n] for n in ACTUATOR_INPUTS]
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


def timed(plant: object, steps: int) -> float:
    """µs per step of `plant.inputs = (0.6, 0.55); plant.step(0.1)`."""
    inputs, step = plant.inputs, plant.step  # type: ignore[attr-defined]
    t0 = time.perf_counter()
    for _ in range(steps):
        inputs[0], inputs[1] = 0.6, 0.55
        step(0.1)
    return (time.perf_counter() - t0) / steps * 1e6


def bench_prebuilt(fmu: UnzippedFmu, steps: int) -> float:
    plant = open_instance(fmu, "bench", {}, ACTUATOR_INPUTS, OUTPUTS)
    try:
        return timed(plant, steps)
    finally:
        plant.close()


def bench_system(ssp: UnzippedSsp, steps: int, substeps: int) -> float:
    plant = System(ssp, "bench", {}, ACTUATOR_INPUTS, OUTPUTS, substeps=substeps)
    try:
        return timed(plant, steps)
    finally:
        plant.close()


def bench_simulate_fmu(path: str, steps: int) -> float:
    from fmpy import simulate_fmu

    t0 = time.perf_counter()
    simulate_fmu(path, stop_time=steps * 0.1, step_size=0.1, output_interval=0.1,
                 start_values={"throttle": 0.6, "nozzle": 0.55}, output=list(OUTPUTS))
    return (time.perf_counter() - t0) / steps * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeat", type=int, default=5, help="interleaved rounds of the two-FMU comparison")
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
    print()
    print(f"the plant of two FMUs (odin-frigg-hull-jets, Jacobi) against the one-FMU plant, interleaved, median of "
          f"{args.repeat}:")
    for version in (2, 3):
        one = UnzippedFmu.open(str(ensure_built("odin-frigg-3dof", version)))
        two = UnzippedSsp.open(str(ensure_built("odin-frigg-hull-jets", version)))
        singles: list[float] = []
        systems: dict[int, list[float]] = {n: [] for n in (1, 2, 4, 8)}
        try:
            for _ in range(args.repeat):
                singles.append(bench_prebuilt(one, args.steps))
                for n in systems:
                    systems[n].append(bench_system(two, args.steps // n, n))
        finally:
            one.close()
            two.close()
        single = statistics.median(singles)
        ratios = [b / a for a, b in zip(singles, systems[1], strict=True)]
        print(f"  FMI {version}: one FMU {single:.2f} µs/step")
        for n, times in systems.items():
            us = statistics.median(times)
            print(f"    substeps {n}: {us:7.2f} µs/step ({us / single:.2f}x one FMU; {us / n:.2f} µs per substep)")
        ratio = statistics.median(ratios)
        print(f"    target <= 2.5x at substeps = 1: {'met' if ratio <= 2.5 else 'NOT met'} (median {ratio:.2f}x, "
              f"{min(ratios):.2f}-{max(ratios):.2f})")


if __name__ == "__main__":
    main()
