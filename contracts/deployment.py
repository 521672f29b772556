"""How a run is carried out, beside what it simulates: what it writes and the live view (`[output]`), which
services share a process and how they are scheduled (`[deployment]`)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, field_validator

from usvcosim.contracts.base import Section


class Output(Section):
    plots: bool = True
    mcap: bool = True
    scene_hz: float = Field(2.0, ge=0.0, le=100.0, description="Scenes (foxglove.SceneUpdate, channel /scene) per "
                            "second of simulated time in recording.mcap, for replay in Foxglove; 0: none")
    live: bool = Field(False, description="A Foxglove live server (services.live), an observer on the bus")
    live_host: str = Field("127.0.0.1", description="Where the live server listens (0.0.0.0: every interface)")
    live_port: int = Field(8765, ge=1, le=65535, description="Its WebSocket port: ws://live_host:live_port")
    live_rate_hz: float = Field(10.0, gt=0.0, le=100.0, description="Scenes and messages per key per second "
                                "of wall time the viewer gets at most (lockstep runs far faster)")


class Deployment(Section):
    """Which services of a distributed run share a process (an in-process run has one anyway). Services in
    one process hand each other their messages in memory, under one lock, and still put every message on
    the bus for the rest (the recorder, other hosts); each keeps its own session, credentials, liveliness
    and status, so the run sees the same services. An observer (the recorder) always has a process of
    its own."""

    processes: Literal["auto", "per-service", "per-vessel", "shared"] = Field(
        "auto", description="auto (the default): shared in lockstep when a central service (traffic, a "
        "central COLAV or plant) couples the vessels every step, per-vessel otherwise and in realtime; "
        "per-service: one process each; per-vessel: a vessel's services (its plant, controller, COLAV) in one "
        "process, central services one each; shared: every service but the observers in one process")
    groups: list[list[str]] = Field(default_factory=list, description="Explicit groups of service instances "
                                    "(e.g. [\"plant@odin\", \"controller@odin\"]), one process each, instead of "
                                    "`processes`; a service in no group has a process of its own")
    realtime_priority: Literal["auto"] | int = Field(
        "auto", description="Realtime runs: the processes of the loop's services (not the observers', not the "
        "runner's) run under SCHED_FIFO at this priority (1-99), so the burst of work every tick starts does not "
        "queue a vessel's state behind the recorder; auto (the default): 20 where the host allows it (CAP_SYS_NICE, "
        "or `ulimit -r` at least that), normal scheduling elsewhere; 0: never. A number the host does not allow "
        "is refused before the run starts. Lockstep runs keep normal scheduling")

    idle_poll: Literal["auto", "on", "off"] = Field(
        "auto", description="Realtime runs: while the loop's processes run they ask Linux to keep the CPUs out "
        "of idle states (PM QoS: 0 us written to /dev/cpu_dma_latency, as cyclictest does), so a message or a "
        "tick wakes a process without an idle state's exit latency, at the price of CPUs that spin when idle; "
        "auto (the default): where the host allows it (root), else nothing; on: refused before the run starts "
        "where it does not; off: the host's power management as it is. Lockstep runs never ask")

    hosts: Literal["one", "netns"] = Field(
        "one", description="Where the processes run: on this host (one), or on hosts of their own, one Linux "
        "network namespace each (netns, as `usvcosim run --netns`): the shore (the runner, its router, the "
        "recorder, traffic, a central COLAV) and one per vessel (its router, plant, controller, COLAV), joined "
        "by a LAN; needs root")
    uplink_kbps: dict[str, float] = Field(
        default_factory=dict, description="hosts = netns: a host's link (shore, or a vessel's name) limited to "
        "this many kbit/s both ways (a tc tbf on its veth)")

    @field_validator("uplink_kbps")
    @classmethod
    def _rates(cls, v: dict[str, float]) -> dict[str, float]:
        bad = sorted(k for k, x in v.items() if not (x > 0 and x < 1e7))
        if bad:
            raise ValueError(f"{', '.join(bad)}: a rate in kbit/s, above 0")
        return v

    @field_validator("realtime_priority", mode="before")
    @classmethod
    def _priority(cls, v: Any) -> Any:
        if v == "auto" or (type(v) is int and 0 <= v <= 99):
            return v
        raise ValueError(f"{v!r}: \"auto\", or a SCHED_FIFO priority from 1 to 99 (0: never)")
