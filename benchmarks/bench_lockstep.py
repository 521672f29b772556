"""Lockstep throughput: distributed (one process per service over Zenoh) vs --in-process, in one
run, plus the cost of contract encode/decode.

    python benchmarks/bench_lockstep.py [--steps 3000] [--repeat 3] [--variants]

Prints steps/s of the two-vessel autopilot scenario distributed (median, min and max of --repeat
runs: a 2-core VM's scheduling makes single runs vary by +-15 %) and in-process, their ratio, and
µs per message for pydantic JSON encode/decode of the hot-path messages. --variants adds the
designs this one was measured against: the strict barrier (step k only after every service
reported k-1), one plant process for both vessels.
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
from usvcosim.contracts.scenario import load_scenario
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


def distributed(overrides: list[str], repeat: int, out: Path) -> tuple[list[float], RunSummary]:
    sc = load_scenario(ROOT / "scenarios" / "autopilot-step.toml", overrides)
    rates: list[float] = []
    summaries = [run_scenario(sc, out / str(i), plots=False).summary for i in range(repeat)]
    for s in summaries:
        assert s.completed and s.timing.steps_per_s is not None
        rates.append(s.timing.steps_per_s)
    return rates, summaries[-1]


def line(name: str, rates: list[float], base: float) -> str:
    med = statistics.median(rates)
    return (f"  {name:34s}: {med:8.1f} steps/s (min {min(rates):.0f}, max {max(rates):.0f}; "
            f"{med / base:.3f} x in-process)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--variants", action="store_true")
    args = parser.parse_args()
    length = [f"simulation.duration_s={args.steps * 0.1}"]
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        sc = load_scenario(ROOT / "scenarios" / "autopilot-step.toml", length)
        inproc = run_scenario(sc, tmp / "inproc", in_process=True, plots=False).summary
        rates, dist = distributed(length, args.repeat, tmp / "dist")
        same = (tmp / "dist" / "0" / "timeseries.csv").read_bytes() == (
            tmp / "inproc" / "timeseries.csv").read_bytes()
        variants = {}
        if args.variants:
            variants["strict barrier (report_every=1)"] = distributed(
                [*length, "simulation.report_every=1"], args.repeat, tmp / "every-step")[0]
            variants["one plant for both vessels"] = distributed(
                [*length, 'plant.placement="central"'], args.repeat, tmp / "central-plant")[0]
    i = inproc.timing.steps_per_s
    d = statistics.median(rates)
    print(f"two vessels, {args.steps} lockstep steps, {args.repeat} runs: plant@odin, plant@frigg, "
          "controller@odin, controller@frigg, recorder (CSV + MCAP on)")
    print(f"  in-process                        : {i:8.1f} steps/s (baseline)")
    print(line("distributed (default)", rates, i))
    print(f"      step wall p50 {dist.timing.step_wall_p50_ms} ms, p99 {dist.timing.step_wall_p99_ms} ms "
          f"(per-window means); identical timeseries.csv: {same}")
    for name, r in variants.items():
        print(line(name, r, i))
    print(f"  target >= 1500 steps/s distributed: {'met' if d >= 1500 else 'NOT met'} (median)")
    print("contract codec (pydantic JSON), µs per message:")
    for topic, (enc, dec, size) in bench_codec().items():
        print(f"  {topic:8s} encode {enc:6.2f}  decode {dec:6.2f}  ({size} bytes)")


if __name__ == "__main__":
    main()
