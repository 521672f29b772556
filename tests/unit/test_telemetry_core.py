"""The pure parts of the timing telemetry: the clock offset estimate, the records a telemetry message
unrolls into, the slow-step fault the telemetry test injects."""

from __future__ import annotations

import json

from usvcosim.contracts.messages import (
    ClockOffsets,
    Delivery,
    Header,
    HostClock,
    StepTiming,
    Telemetry,
    VesselState,
)
from usvcosim.services.channels import telemetry_records
from usvcosim.services.runtime.faults import parse
from usvcosim.services.runtime.probe import offset_of


def header(step: int) -> Header:
    return Header(run_id="r", source="plant@odin", seq=0, step=step, sim_time_s=step * 0.1, sent_ns=0)


def test_the_offset_is_the_service_clock_minus_the_midpoint_and_the_rtt_bounds_it():
    # the service's clock runs 5 ms ahead; the query takes 1 ms out and 3 ms back
    t1 = 1_000_000_000
    t_service = t1 + 1_000_000 + 5_000_000
    t2 = t1 + 4_000_000
    offset, rtt = offset_of(t1, t_service, t2)
    assert rtt == 4.0
    assert offset == 4.0  # 5 ms true, 1 ms of asymmetry: within +- rtt / 2 of the truth
    assert abs(offset - 5.0) <= rtt / 2
    assert offset_of(t1, t1 + 2_000_000, t1 + 4_000_000) == (0.0, 4.0)  # symmetric path, same clock


def test_telemetry_unrolls_into_one_record_per_step_delivery_and_clock():
    steps = [StepTiming(step=k, t_s=k * 0.1, compute_ms=0.5 + k, wait_ms=0.1) for k in range(3)]
    d = Delivery(link="radio", key="usvcosim/r/plant/frigg/state", stamp=1, step=4, t_s=0.4, latency_ms=300.0)
    msg = Telemetry(header=header(2), service="controller@odin", host="h", steps=steps, deliveries=[d])
    out = list(telemetry_records(msg))
    timing = "/timing/controller@odin"
    assert [(topic, t) for topic, t, _ in out] == [(timing, 0), (timing, 100_000_000), (timing, 200_000_000),
                                                   ("/latency/controller@odin/radio", 400_000_000)]
    assert [r.compute_ms for _, _, r in out[:3]] == [0.5, 1.5, 2.5]
    clocks = ClockOffsets(header=header(50), clocks=[HostClock(service="plant@odin", host="h", offset_ms=0.1,
                                                                rtt_ms=0.4)])
    assert [(t, json.loads(r.model_dump_json())["offset_ms"]) for _, t, r in telemetry_records(clocks)] == [
        (5_000_000_000, 0.1)]
    state = VesselState(header=header(0), vessel="odin", north_m=0, east_m=0, heading_rad=0, surge_mps=0, sway_mps=0,
                        yaw_rate_rps=0)
    assert list(telemetry_records(state)) == []


def test_the_slow_step_fault_slows_one_step_only():
    f = parse("controller@odin:slow_ms=20;controller@odin:slow_at=30;plant@odin:slow_ms=5", "controller@odin")
    assert (f.slow_ms, f.slow_at) == (20.0, 30)
