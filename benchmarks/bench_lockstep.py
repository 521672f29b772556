"""Lockstep throughput: distributed (one process per service over Zenoh) vs --in-process, in one
run, plus the cost of contract encode/decode.

    python benchmarks/bench_lockstep.py [--steps 3000]

Prints steps/s for both and their ratio, and µs per message for pydantic JSON encode/decode of
the hot-path messages (VesselState, ActuatorCommand, ClockTick, StepDone).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from contracts.messages import (
    ActuatorCommand,
    AutopilotTelemetry,
    ClockTick,
    Header,
    StepDone,
    VesselState,
    decode,
    encode,
)
from contracts.scenario import load_scenario
from services.runtime.runner import run_scenario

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
        "tick": ClockTick(header=h, mode="lockstep", final_step=1000),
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    args = parser.parse_args()
    duration = args.steps * 0.1
    sc = load_scenario(ROOT / "scenarios" / "autopilot-step.toml", [f"simulation.duration_s={duration}"])
    with tempfile.TemporaryDirectory() as tmp:
        dist = run_scenario(sc, Path(tmp) / "dist", plots=False).summary
        inproc = run_scenario(sc, Path(tmp) / "inproc", in_process=True, plots=False).summary
        same = (Path(tmp) / "dist" / "timeseries.csv").read_bytes() == (Path(tmp) / "inproc" /
                                                                         "timeseries.csv").read_bytes()
    d, i = dist["timing"]["steps_per_s"], inproc["timing"]["steps_per_s"]
    print(f"two vessels, {args.steps} lockstep steps (plant, 2 controllers, recorder; CSV + MCAP on)")
    print(f"  distributed : {d:9.1f} steps/s   step wall p50 {dist['timing']['step_wall_p50_ms']} ms, "
          f"p99 {dist['timing']['step_wall_p99_ms']} ms")
    print(f"  in-process  : {i:9.1f} steps/s")
    print(f"  ratio distributed / in-process: {d / i:.3f}; identical timeseries.csv: {same}")
    print(f"  target >= 1500 steps/s distributed: {'met' if d >= 1500 else 'NOT met'}")
    print("contract codec (pydantic JSON), µs per message:")
    for topic, (enc, dec, size) in bench_codec().items():
        print(f"  {topic:8s} encode {enc:6.2f}  decode {dec:6.2f}  ({size} bytes)")


if __name__ == "__main__":
    main()
