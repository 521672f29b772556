"""The same two-vessel autopilot scenario (scenarios/autopilot-step.toml: same FMU, same gains, same
steps) run by other ways of stepping an FMU, in one run, interleaved:

1. floor: a plain Python loop over the FMU with pre-built ctypes buffers (usvcosim.fmus.instance) and
   the autopilot called inline: no middleware at all;
2. libcosimpy (the Open Simulation Platform's libcosim): both FMUs in one execution, the autopilot
   applied from Python every step through an override manipulator, states read by a last-value
   observer;
3. fmpy.simulate_fmu, the autopilot in its step_finished callback (one vessel per call: the two
   vessels do not interact under autopilot);
4. usvcosim in-process (the recorder inline, and in a process of its own: what a run gets whose
   recorder takes in 40,000 messages or more) and distributed (lockstep).

Prints µs per step, steps/s and the ratio to the floor (median over --repeat runs), and checks that
every method's final state agrees with usvcosim's to 1e-6.

    python benchmarks/bench_peers.py [--repeat 5] [--duration S] [--no-distributed]  (libcosimpy: '.[bench]')
"""

from __future__ import annotations

import argparse
import math
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from usvcosim.contracts.plant import ACTUATOR_INPUTS as INPUTS
from usvcosim.contracts.plant import OUTPUTS
from usvcosim.contracts.scenario import Scenario
from usvcosim.contracts.scenario_file import load_scenario
from usvcosim.contracts.vessel import ODIN_FRIGG
from usvcosim.fmus.build import ensure_built
from usvcosim.fmus.instance import UnzippedFmu, open_instance
from usvcosim.services.algorithms.autopilot import Autopilot
from usvcosim.services.controller.core import Plan

ROOT = Path(__file__).resolve().parents[1]
STATE = ("north_m", "east_m", "heading_rad", "surge_mps", "sway_mps", "yaw_rate_rps")  # = OUTPUTS[:6], in order
Final = dict[str, tuple[float, ...]]


def controllers(sc: Scenario) -> dict[str, tuple[Plan, Autopilot]]:
    h = sc.simulation.step_s
    return {v.name: (Plan(v.plan, v.heading_deg, v.surge_mps),
                     Autopilot(sc.controller, ODIN_FRIGG, h, v.surge_mps, math.radians(v.heading_deg)))
            for v in sc.vessels}


def command(plan: Plan, ap: Autopilot, t: float, s: tuple[float, ...]) -> tuple[float, float]:
    """The controller's step: s = (north, east, heading, surge, sway, yaw rate)."""
    speed, heading = plan.at(t)
    out = ap.step(speed, heading, s[2], s[3], s[4], s[5])
    return out.throttle, out.nozzle


def params(v: object) -> dict[str, float]:
    """The FMU's initial-state parameters of a vessel (the plant interface's *_0)."""
    return {"north_0": v.north_m, "east_0": v.east_m, "heading_0": math.radians(v.heading_deg),  # type: ignore[attr-defined]
            "surge_0": v.surge_mps, "sway_0": 0.0, "yaw_rate_0": 0.0}  # type: ignore[attr-defined]


def floor(sc: Scenario, fmu_path: str) -> tuple[float, Final]:
    fmu = UnzippedFmu.open(fmu_path)
    plants = {v.name: open_instance(fmu, v.name, params(v), INPUTS, OUTPUTS) for v in sc.vessels}
    ctl = controllers(sc)
    names = list(plants)
    h, n = sc.simulation.step_s, sc.simulation.steps
    t0 = time.perf_counter()
    for k in range(n):
        t = k * h
        for name in names:
            p = plants[name]
            p.inputs[0], p.inputs[1] = command(*ctl[name], t, tuple(p.outputs[:6]))
            p.step(h)
    wall = time.perf_counter() - t0
    final = {name: tuple(p.outputs[:6]) for name, p in plants.items()}
    for p in plants.values():
        p.close()
    fmu.close()
    return wall, final


def libcosim(sc: Scenario, fmu_path: str) -> tuple[float, Final]:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    h, n = sc.simulation.step_s, sc.simulation.steps
    ex = CosimExecution.from_step_size(step_size=int(round(h * 1e9)))
    manip = CosimManipulator.create_override()
    obs = CosimObserver.create_last_value()
    ex.add_manipulator(manip)
    ex.add_observer(obs)
    idx: dict[str, int] = {}
    slaves = []
    refs: dict[str, int] = {}
    for v in sc.vessels:
        slave = CosimLocalSlave(fmu_path, v.name)
        slaves.append(slave)  # alive as long as the execution
        i = ex.add_local_slave(slave)
        idx[v.name] = i
        refs = {var.name.decode(): var.reference for var in ex.slave_variables(i)}
        for key, value in params(v).items():
            ex.real_initial_value(i, refs[key], value)
    out_refs = [refs[o] for o in OUTPUTS]
    in_refs = [refs[i] for i in INPUTS]
    ctl = controllers(sc)
    # the states at t = 0 are the initial conditions (the FMU's *_0 parameters)
    states = {v.name: (v.north_m, v.east_m, math.radians(v.heading_deg), v.surge_mps, 0.0, 0.0) for v in sc.vessels}
    t0 = time.perf_counter()
    for k in range(n):
        t = k * h
        for name, i in idx.items():
            manip.slave_real_values(i, in_refs, list(command(*ctl[name], t, states[name])))
        ex.step(1)
        for name, i in idx.items():
            states[name] = tuple(obs.last_real_values(i, out_refs)[:6])
    wall = time.perf_counter() - t0
    final = dict(states)
    return wall, final


def simulate_fmu(sc: Scenario, fmu_path: str) -> tuple[float, Final]:
    from fmpy import read_model_description
    from fmpy import simulate_fmu as sim
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(fmu_path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    h, n = sc.simulation.step_s, sc.simulation.steps
    final: Final = {}
    wall = 0.0
    out_vr = [vr[o] for o in OUTPUTS]
    in_vr = [vr[i] for i in INPUTS]
    with tempfile.TemporaryDirectory() as tmp:
        from fmpy import extract

        unzipped = extract(fmu_path, unzipdir=tmp)
        for v in sc.vessels:
            plan, ap = controllers(sc)[v.name]
            fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                            instanceName=v.name)

            def step_finished(time_s: float, recorder: object, fmu: FMU2Slave = fmu, plan: Plan = plan,
                              ap: Autopilot = ap) -> bool:
                fmu.setReal(in_vr, list(command(plan, ap, time_s, tuple(fmu.getReal(out_vr)[:6]))))  # the next step
                return True

            fmu.instantiate()
            fmu.setupExperiment(startTime=0.0)
            for key, value in params(v).items():
                fmu.setReal([vr[key]], [value])
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            fmu.setReal(in_vr, list(command(plan, ap, 0.0, tuple(fmu.getReal(out_vr)[:6]))))  # step 0's command
            t0 = time.perf_counter()
            sim(unzipped, stop_time=n * h, step_size=h, output_interval=h, fmu_instance=fmu, initialize=False,
                terminate=False, step_finished=step_finished, output=list(OUTPUTS), model_description=md)
            wall += time.perf_counter() - t0
            final[v.name] = tuple(fmu.getReal(out_vr)[:6])
            fmu.terminate()
            fmu.freeInstance()
    return wall, final


def usvcosim(sc: Scenario, in_process: bool, observers_apart: bool = False) -> tuple[float, Final]:
    from usvcosim.services.results.timeseries import read_timeseries
    from usvcosim.services.runtime.runner import run_scenario

    with tempfile.TemporaryDirectory() as tmp:
        r = run_scenario(sc, Path(tmp) / "run", in_process=in_process, plots=False,
                         observer_processes=observers_apart)
        d = read_timeseries(Path(tmp) / "run" / "timeseries.csv")
        # the last row is the state at t_(n-1); the final state (after n steps) is in the recording
        from usvcosim.services.results.recording import read_messages

        last: dict[str, tuple[float, ...]] = {}
        import json

        for channel, message in read_messages(Path(tmp) / "run" / "recording.mcap"):
            if channel.topic.endswith("/state"):
                m = json.loads(message.data)
                if m["header"]["step"] == sc.simulation.steps:
                    last[m["vessel"]] = tuple(m[f] for f in STATE)
        assert r.summary.completed and len(d["t_s"]) == sc.simulation.steps
        return r.summary.wall_time_s, last


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scenario's 120)")
    parser.add_argument("--no-distributed", action="store_true")
    args = parser.parse_args()
    extra = [f"simulation.duration_s={args.duration}"] if args.duration else []
    sc = load_scenario(ROOT / "scenarios" / "autopilot-step.toml", ["output.plots=false", *extra])
    fmu_path = str(ensure_built("odin-frigg-3dof", 2))
    methods: dict[str, Callable[[], tuple[float, Final]]] = {
        "floor: fmpy ctypes loop": lambda: floor(sc, fmu_path),
        "libcosimpy": lambda: libcosim(sc, fmu_path),
        "fmpy.simulate_fmu": lambda: simulate_fmu(sc, fmu_path),
        "usvcosim in-process": lambda: usvcosim(sc, True),
        "usvcosim in-proc., rec. apart": lambda: usvcosim(sc, True, observers_apart=True),
    }
    if not args.no_distributed:
        methods["usvcosim distributed"] = lambda: usvcosim(sc, False)
    walls: dict[str, list[float]] = {m: [] for m in methods}
    finals: dict[str, Final] = {}
    for _ in range(args.repeat):
        for name, fn in methods.items():
            try:
                wall, final = fn()
            except ImportError as exc:
                print(f"{name}: skipped ({exc})")
                walls[name] = []
                continue
            walls[name].append(wall)
            finals[name] = final
        methods = {m: f for m, f in methods.items() if walls[m]}
    n = sc.simulation.steps
    reference = finals["usvcosim in-process"]
    base = statistics.median(walls["floor: fmpy ctypes loop"]) / n
    print(f"two vessels under autopilot, {n} steps, median of {args.repeat} (interleaved)")
    print(f"{'method':30s} {'µs/step':>9s} {'steps/s':>9s} {'x floor':>8s}  final state vs usvcosim")
    for name, w in walls.items():
        if not w:
            continue
        per = statistics.median(w) / n
        diff = max(abs(a - b) for v in reference for a, b in zip(finals[name][v], reference[v], strict=True))
        print(f"{name:30s} {per * 1e6:9.1f} {1 / per:9.0f} {per / base:8.2f}  max |diff| {diff:.1e} "
              f"{'ok' if diff <= 1e-6 else 'DIFFERS'}")


if __name__ == "__main__":
    main()
