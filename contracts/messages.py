"""Every message on the bus: pydantic v2 models, strict, versioned.

Each message carries a `Header`: who sent it, its sequence number, the step it is stamped with
(the step whose simulation time it describes, see docs/ARCHITECTURE.md) and the wall-clock send
time in ns (for link latency telemetry). Encoding is JSON (`encode`/`decode`), so non-Python
clients can rely on the JSON Schemas exported into contracts/schemas/.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import ClassVar, Literal

from pydantic import Field, ValidationError

from usvcosim.contracts.base import ColregsRole, Finite, SegmentKind, Strict, Turn

SCHEMA_VERSION: Literal[1] = 1
ServiceState = Literal["ready", "running", "stopped", "failed"]
ClockMode = Literal["lockstep", "realtime"]


class Header(Strict):
    """Common header of every bus message."""

    version: Literal[1] = SCHEMA_VERSION
    run_id: str
    source: str = Field(description="Service instance that sent it, e.g. 'controller@odin'")
    seq: int = Field(ge=0, description="Per-publisher sequence number")
    step: int = Field(ge=0, description="Step index the content is valid at")
    sim_time_s: Finite = Field(ge=0.0)
    sent_ns: int = Field(ge=0, description="Wall-clock send time, time.time_ns()")


class Message(Strict):
    """Base of every bus message; `topic` is the last key segment it travels on."""

    topic: ClassVar[str]
    header: Header


class VesselState(Message):
    """Plant output for one vessel at t_k (eqs. 3.1, 3.8): NED pose and body velocities."""

    topic: ClassVar[str] = "state"
    vessel: str
    north_m: Finite
    east_m: Finite
    heading_rad: Finite
    surge_mps: Finite
    sway_mps: Finite
    yaw_rate_rps: Finite
    rpm: Finite | None = None
    nozzle_angle_rad: Finite | None = None
    thrust_n: Finite | None = None
    tau_u_n: Finite | None = None
    tau_v_n: Finite | None = None
    tau_r_nm: Finite | None = None
    applied_throttle: Finite | None = Field(None, description="The throttle demand the plant held over the step "
                                            "that ended here (None for the initial state)")
    applied_nozzle: Finite | None = Field(None, description="The nozzle demand it held over that step")


class AutopilotTelemetry(Strict):
    """The autopilot's internal references at t_k (thesis ch. 4), for tracking plots."""

    surge_setpoint_mps: Finite
    surge_ref_mps: Finite  # u_d after the reference model (4.9-4.14)
    heading_setpoint_rad: Finite
    heading_ref_rad: Finite  # psi_d after the reference model (4.15)
    yaw_rate_ref_rps: Finite  # r_d after (4.6)-(4.7) and the reference model
    tau_u_n: Finite  # (4.1a)/(4.4a)
    tau_r_nm: Finite  # (4.1b)/(4.4b)


class ActuatorCommand(Message):
    """Controller output for one vessel, held over [t_k, t_k+1): both jets' demands (4.16-4.17)."""

    topic: ClassVar[str] = "command"
    vessel: str
    throttle: Finite = Field(ge=0.0, le=1.0)
    nozzle: Finite = Field(ge=0.0, le=1.0)
    autopilot: AutopilotTelemetry | None = None


class ReferenceCommand(Message):
    """Controller output for a vessel whose plant brings its own low-level control (plant.interface =
    reference), held over [t_k, t_k+1): the guidance's references; the thesis's autopilot is not run."""

    topic: ClassVar[str] = "reference"
    vessel: str
    surge_mps: Finite = Field(description="The surge speed set-point (the formation guidance's or the plan's)")
    heading_rad: Finite = Field(description="The heading set-point psi_d (4.5)")
    yaw_rate_rps: Finite = Field(description="r_d = -sat(k_f (psi - psi_d)) (4.6-4.7), for a plant that takes a "
                                 "yaw-rate reference")


class FormationStatus(Message):
    """Formation guidance state of one controller instance at t_k (thesis ch. 6)."""

    topic: ClassVar[str] = "formation"
    vessel: str = Field(description="The controller's vessel, or '_' for the central controller")
    theta: Finite
    segment: SegmentKind
    path_north_m: Finite
    path_east_m: Finite
    path_angle_rad: Finite
    barycenter_north_m: Finite
    barycenter_east_m: Finite
    along_track_error_m: Finite
    cross_track_error_m: Finite
    los_course_rad: Finite
    formation_along_m: Finite
    formation_cross_m: Finite
    inter_vessel_distance_m: Finite
    collision_task_active: bool
    waypoints_reached: int = Field(ge=0)
    next_waypoint: int = Field(ge=0)
    route_finished: bool
    avoiding: bool = Field(description="A COLAV replacement segment is being followed (6.3.2)")


class ObstacleTrack(Strict):
    """One obstacle as sensed (course over ground, not heading; Assumption 5.1)."""

    name: str
    north_m: Finite
    east_m: Finite
    course_rad: Finite
    speed_mps: Finite = Field(ge=0.0)
    radius_m: Finite = Field(gt=0.0)


class ObstacleTracks(Message):
    """All obstacles at t_k (ground truth or sensed tracks)."""

    topic: ClassVar[str] = "tracks"
    ground_truth: bool
    tracks: list[ObstacleTrack]


class ColavStatus(Message):
    """COLAV decision for the formation at t_k (thesis ch. 5), from the central COLAV or one vessel's."""

    topic: ClassVar[str] = "colav"
    vessel: str = Field(description="The COLAV instance's vessel, or '_' for the central one")
    ca_mode: bool
    critical_mode: bool
    obstacle: str | None = None
    colregs: ColregsRole | None = None
    turn: Turn = "none"
    avoidance_course_rad: Finite | None = Field(None, description="Course of the replacement segment; None: "
                                                "keep to the route (or, in ca_mode, keep course and speed)")
    path_update: Literal["continue", "restart"] = "continue"
    speed_mps: Finite | None = Field(None, ge=0.0, description="The along-track speed the formation is to sail "
                                     "(U_d, 6.32); None: the mission speed")
    safety_angle_rad: Finite | None = None
    distance_m: Finite | None = None
    t_cpa_s: Finite | None = None
    diagnostics: dict[str, Finite] = Field(default_factory=dict, description="What the method wants recorded "
                                           "(SB-MPC: its hazard, the chosen offset and speed factor)")


class ClockTick(Message):
    """Master clock. Lockstep: every step up to `horizon` may be computed as soon as its inputs are in;
    `header.step` is the last step every barrier member has confirmed. Realtime: step `header.step` is
    due now (`horizon` = `header.step`)."""

    topic: ClassVar[str] = "tick"
    mode: ClockMode
    final_step: int = Field(ge=0, description="Index of the last step of the run")
    horizon: int = Field(ge=0, description="Last step that may be computed now")
    report_every: int = Field(1, ge=1, description="Send `done` for the steps k with k % report_every == 0 "
                              "and for the final step (more are harmless)")
    resend: bool = Field(False, description="Lockstep stall: re-publish what you produced from the step before "
                         "header.step on (a message lost while routes were still forming is recovered)")

    @staticmethod
    def is_report_step(k: int, report_every: int, final_step: int) -> bool:
        """Whether barrier members confirm step k with a `done`."""
        return k % report_every == 0 or k == final_step


class StepDone(Message):
    """A service has published everything it produces for steps up to k (see ClockTick.report_every)."""

    topic: ClassVar[str] = "done"
    service: str
    compute_ns: int = Field(ge=0)
    also: list[str] = Field(default_factory=list, description="Realtime: other services of the same process that "
                            "finished step k too (one done for a process's services; the runner takes it only "
                            "for services it knows share the process)")


class StepTiming(Strict):
    """One step of one service, as its adapter timed it (wall clock of the service's host)."""

    step: int = Field(ge=0)
    t_s: Finite = Field(ge=0.0, description="Its simulated time")
    compute_ms: float = Field(ge=0.0, description="Wall time of the core's step()")
    wait_ms: float = Field(ge=0.0, description="Lockstep: from when the clock let the step run (and the step "
                           "before was done) until its last input was in. Realtime: from the tick's send (the "
                           "runner's clock) to the step's start: the tick's transport and the queue before it")


class Delivery(Strict):
    """One message delivered to a service over an emulated link (services.runtime.links)."""

    link: str = Field(description="The logical link(s) crossed, e.g. 'radio' or 'sensor+radio'")
    key: str
    stamp: int = Field(ge=0, description="The step the message is stamped with")
    step: int = Field(ge=0, description="The receiver's step it was delivered for (realtime: the latest tick)")
    t_s: Finite = Field(ge=0.0, description="That step's simulated time")
    latency_ms: float = Field(description="Lockstep: its age when used, in simulated ms. Realtime: send to "
                              "release, wall clock (transport + the emulated delay)")
    transport_ms: float | None = Field(None, description="Realtime: send to arrival, before the emulated delay")


class Telemetry(Message):
    """A service's timing since its last report: every step's compute and input wait, and every message
    it got over an emulated link. Sent with `done` (realtime: every TELEMETRY_EVERY steps); the recorder
    and the live view turn it into one record per step (services.telemetry)."""

    topic: ClassVar[str] = "telemetry"
    service: str
    host: str
    steps: list[StepTiming] = Field(default_factory=list)
    deliveries: list[Delivery] = Field(default_factory=list)


class HostClock(Strict):
    """One service's clock seen from the runner by a ping exchange (NTP's offset estimate)."""

    service: str
    host: str
    offset_ms: float = Field(description="Its clock minus the runner's: t_service - (t_sent + t_received) / 2")
    rtt_ms: float = Field(ge=0.0, description="Round trip of the exchange; the offset is known to +- rtt / 2")


class StepInProgress(Strict):
    """The step a service's core is inside, and for how long it has been."""

    step: int = Field(ge=0)
    for_s: Finite = Field(ge=0.0)


class PingAnswer(Strict):
    """A service's answer on its `ping` queryable (not a bus message): its host and clock, for the runner's
    clock probe, and the step its core is inside while it steps, so a stalled barrier names a core that
    does not return rather than those waiting for its outputs."""

    host: str
    time_ns: int = Field(ge=0, description="time.time_ns() when it answered")
    stepping: StepInProgress | None = None


class ClockOffsets(Message):
    """The runner's clock probe, at the start and every few seconds: how far each service's clock is off."""

    topic: ClassVar[str] = "clock_offset"
    clocks: list[HostClock]


class DeadlineMiss(Message):
    """Realtime: when tick step + 1 was due, these barrier members had not reported step `header.step`."""

    topic: ClassVar[str] = "deadline_miss"
    services: list[str]


class LinkSamples(Strict):
    """What one receiver saw of one logical link (lockstep: the age of what each step used, in
    simulated ms; realtime: wall-clock delivery latency and the transport's own latency)."""

    messages: int = Field(ge=0)
    dropped: int = Field(ge=0)
    latencies_ms: list[float] = Field(default_factory=list)
    transport_ms: list[float] = Field(default_factory=list)


class EncounterRecord(Strict):
    """One COLAV encounter: CA mode entered at t_in_s for `obstacle`, left at t_out_s (5.12-5.15)."""

    obstacle: str
    colregs: ColregsRole
    turn: Turn
    critical_mode: bool
    t_in_s: float
    t_out_s: float | None = None


class CoreReport(Strict):
    """What a service core hands to the run summary when it stops (the typed hook of `Core.report`)."""

    steps: int = Field(0, ge=0)
    dropped_messages: int = Field(0, ge=0, description="Malformed or foreign messages received and dropped")
    resends: int = Field(0, ge=0, description="Barrier stalls this service answered by publishing again")
    links: dict[str, LinkSamples] = Field(default_factory=dict, description="Per logical link it receives over")
    encounters: list[EncounterRecord] = Field(default_factory=list, description="COLAV: the encounter log")
    refused: dict[str, int] = Field(default_factory=dict, description="Messages refused, by reason: malformed, "
                                    "foreign_run, wrong_source (not its key's owner), replayed")


class ServiceStatus(Message):
    """Life-cycle of one service instance, with its report."""

    topic: ClassVar[str] = "status"
    service: str
    pid: int
    state: ServiceState
    detail: str = ""
    report: CoreReport = Field(default_factory=CoreReport)
    scheduling: str = Field("", description="How its process is scheduled: \"normal\" or \"SCHED_FIFO 20\" "
                            "(deployment.realtime_priority), \", idle polling\" after it where it holds the CPUs out "
                            "of idle states (deployment.idle_poll)")
    scenario: str = Field("", description="The digest of the scenario it was started with "
                          "(contracts.scenario_file.scenario_digest); the runner refuses one that differs from "
                          "its own. Empty: not checked (an external participant need not send it)")


#: RunControl.reason of a run that completed; otherwise "<service> failed: <why>".
END_OF_RUN = "end of run"


class RunControl(Message):
    """Runner to services: stop now (end of run, failure or Ctrl-C).

    A completed run stops in two phases: first the observers (`scope = "observers"`), which work
    through what is still on its way to them while every barrier member stays up to deliver it (a
    member that closed its session dropped what it had not yet sent to a recorder behind the clock),
    then everyone (`scope = "all"`)."""

    topic: ClassVar[str] = "control"
    command: Literal["stop"]
    reason: str = ""
    completed_steps: int = Field(0, ge=0, description="Steps every barrier member finished; observers "
                                 "(the recorder) drain their inputs up to here before stopping")
    scope: Literal["all", "observers"] = Field("all", description="Who stops: everyone, or the observers "
                                               "only (barrier members stay up and keep their sessions)")


#: The runtime's own messages (the clock, the barrier, the supervisor, the stop): every run has them. The
#: service kinds' messages are declared by their kinds (`Core.messages`), and the registry of kinds
#: (usvcosim.services.kinds.message_types) joins the two into the table every receiver decodes by.
PROTOCOL_MESSAGES: tuple[type[Message], ...] = (ClockTick, StepDone, ServiceStatus, RunControl, Telemetry,
                                                 ClockOffsets, DeadlineMiss)
#: Every message defined here, the built-in kinds' among them (their JSON Schemas are exported).
CONTRACT_MESSAGES: tuple[type[Message], ...] = (VesselState, ActuatorCommand, ReferenceCommand, FormationStatus,
                                                ObstacleTracks, ColavStatus, *PROTOCOL_MESSAGES)


class MalformedMessage(ValueError):
    """Payload that is not valid JSON or does not meet the schema of its topic."""


def encode(msg: Message) -> bytes:
    return msg.__pydantic_serializer__.to_json(msg)


def decode(topic: str, payload: bytes, types: Mapping[str, type[Message]]) -> Message:
    """Decode a payload by its topic in `types` (topic -> message type: the registry's table); raises
    MalformedMessage naming the first problem."""
    cls = types.get(topic)
    if cls is None:
        raise MalformedMessage(f"no message type for topic {topic!r}")
    try:
        return cls.model_validate_json(payload, strict=False)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "<root>"
        raise MalformedMessage(f"{cls.__name__}: {where}: {first['msg']}") from exc
