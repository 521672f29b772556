"""Lockstep throughput: distributed, for each way the services share processes
(deployment.processes), against --in-process, interleaved in one run, plus the cost of contract
encode/decode.

    python benchmarks/bench_lockstep.py [--scenario autopilot|default|formation] [--steps 3000]
                                        [--repeat 3] [--processes per-service,per-vessel,shared] [--variants]

Prints steps/s (median, min and max of --repeat runs: a 2-core VM's scheduling makes single runs
vary by +-15 %), the ratio to in-process and to one process per service, whether each run's
timeseries.csv is byte-identical to in-process, and µs per message for pydantic JSON encode/decode
of the hot-path messages. --variants adds the designs the default was measured against: the strict
barrier (step k only after every service reported k-1), one plant process for both vessels.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from usvcosim.contracts.messages import (
    ActuatorCommand,
    AutopilotTelemetry,
    ClockTick,
    Header,
    StepDone,
    VesselState,
    decode,
    encode,
)
from usvcosim.contracts.scenario_file import load_scenario
from usvcosim.contracts.summary import RunSummary
from usvcosim.services.runtime.runner import run_scenario

ROOT = Path(__file__).resolve().parents[1]


def bench_codec(n: int = 20000) -> dict[str, tuple[float, float]]:
    h = Header(run_id="bench-1234", source="plant", seq=1, step=2, sim_time_s=0.2, sent_ns=time.time_ns())
    msgs = {
        "state": VesselState(header=h, vessel="odin", north_m=1.0, east_m=2.0, heading_rad=0.3, surge_mps=5.0,
                             sway_mps=0.1, yaw_rate_rps=0.01, rpm=1096.0, nozzle_angle_rad=0.01, thrust_n=2000.0,
                             tau_u_n=4000.0, tau_v_n=10.0, tau_r_nm=-38.0),
        "command": ActuatorCommand(header=h, vessel="odin", throttle=0.4, nozzle=0.5, autopilot=AutopilotTelemetry(
            surge_setpoint_mps=5.0, surge_ref_mps=4.9, heading_setpoint_rad=0.1, heading_ref_rad=0.09,
            yaw_rate_ref_rps=0.001, tau_u_n=4000.0, tau_r_nm=10.0)),
        "tick": ClockTick(header=h, mode="lockstep", final_step=1000, horizon=20, report_every=10),
        "done": StepDone(header=h, service="controller@odin", compute_ns=12345),
    }
    out = {}
    for topic, msg in msgs.items():
        t0 = time.perf_counter()
        for _ in range(n):
            payload = encode(msg)
        enc = (time.perf_counter() - t0) / n * 1e6
        t0 = time.perf_counter()
        for _ in range(n):
            decode(topic, payload)
        dec = (time.perf_counter() - t0) / n * 1e6
        out[topic] = (enc, dec, len(payload))
    return out


SCENARIOS = {"autopilot": "autopilot-step.toml", "default": "default.toml", "formation": "formation-route.toml"}


def line(name: str, rates: list[float], base: float, first: float | None) -> str:
    med = statistics.median(rates)
    vs = f", {med / first:.2f} x per-service" if first else ""
    return (f"  {name:36s}: {med:8.1f} steps/s (min {min(rates):.0f}, max {max(rates):.0f}; "
            f"{med / base:.3f} x in-process{vs})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", choices=sorted(SCENARIOS), default="autopilot")
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--processes", default="per-service,per-vessel,shared",
                        help="comma list of deployment.processes to run distributed")
    parser.add_argument("--variants", action="store_true")
    args = parser.parse_args()
    path = ROOT / "scenarios" / SCENARIOS[args.scenario]
    length = [f"simulation.duration_s={args.steps * 0.1}"]
    layouts = {f"distributed, {p}": [f'deployment.processes="{p}"'] for p in args.processes.split(",")}
    if args.variants:
        layouts["strict barrier (report_every=1)"] = ["simulation.report_every=1"]
        layouts["one plant for both vessels"] = ['plant.placement="central"']
    rates: dict[str, list[float]] = {"in-process": [], **{name: [] for name in layouts}}
    identical: dict[str, bool] = {}
    last: dict[str, RunSummary] = {}
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        for r in range(args.repeat):  # interleaved: the VM's speed drifts through a day
            out = tmp / f"inproc-{r}"
            s = run_scenario(load_scenario(path, length), out, in_process=True, plots=False).summary
            rates["in-process"].append(s.timing.steps_per_s or 0.0)
            reference = (out / "timeseries.csv").read_bytes()
            for n, (name, extra) in enumerate(layouts.items()):
                out = tmp / f"{n}-{r}"
                s = run_scenario(load_scenario(path, [*length, *extra]), out, plots=False).summary
                assert s.completed and s.timing.steps_per_s is not None, name
                rates[name].append(s.timing.steps_per_s)
                identical[name] = identical.get(name, True) and (out / "timeseries.csv").read_bytes() == reference
                last[name] = s
    base = statistics.median(rates["in-process"])
    first = next(iter(layouts), None)
    print(f"{path.name}, {args.steps} lockstep steps, {args.repeat} interleaved runs each (CSV + MCAP on), median:")
    print(f"  {'in-process':36s}: {base:8.1f} steps/s (min {min(rates['in-process']):.0f}, "
          f"max {max(rates['in-process']):.0f}; baseline)")
    for name in layouts:
        print(line(name, rates[name], base, statistics.median(rates[first]) if first and name != first else None))
        t = last[name].timing
        procs = len({v.pid for v in last[name].services.values()})
        print(f"      {procs} service processes; step wall p50 {t.step_wall_p50_ms} ms, p99 {t.step_wall_p99_ms} ms "
              f"(per-window means); timeseries.csv identical to in-process: {identical[name]}")
    print("contract codec (pydantic JSON), µs per message:")
    for topic, (enc, dec, size) in bench_codec().items():
        print(f"  {topic:8s} encode {enc:6.2f}  decode {dec:6.2f}  ({size} bytes)")


if __name__ == "__main__":
    main()
