"""summary.json: the outcome of one run, as a typed contract (its JSON Schema is exported with the
messages, contracts/schemas/RunSummary.json).

Built once, in one place (`usvcosim.services.results.summary.build_summary`), from what the clock
measured, what every service reported (`CoreReport`) and the metrics of timeseries.csv.
Percentiles are linear interpolation between closest ranks (numpy's default), everywhere.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from usvcosim.contracts.base import ColregsRole, Turn
from usvcosim.contracts.messages import EncounterRecord


class Block(BaseModel):
    model_config = ConfigDict(extra="forbid")


class PlantInfo(Block):
    fmu: str = Field(description="As the scenario names it (built-in name or path)")
    path: str = Field(description="The FMU or SSP file that ran")
    fmi_version: str = Field(description="Its FMI version (an SSP's components': 1.0+2.0 when mixed)")
    model_name: str
    kind: Literal["fmu", "ssp"] = "fmu"
    interface: Literal["actuator", "reference"] = Field("actuator", description="The level it meets "
                                                        "(contracts.plant)")
    components: list[str] = Field(default_factory=list, description="An SSP's components")


class ServiceSummary(Block):
    """One service instance: how it ended and what it reported."""

    pid: int | None = None
    external: bool = Field(False, description="Joined from outside (--external), not started by the runner")
    exit_code: int | None = None
    state: Literal["ready", "running", "stopped", "failed", "unknown", "in-process"] = "unknown"
    steps: int | None = None
    dropped_messages: int | None = None
    resends: int = 0
    scheduling: str | None = Field(None, description="How its process was scheduled: normal, or SCHED_FIFO and "
                                   "the priority (deployment.realtime_priority); ', idle polling' after it "
                                   "where it held the CPUs out of idle states (deployment.idle_poll)")
    detail: str | None = Field(None, description="Why it failed")
    encounters: list[EncounterRecord] | None = Field(None, description="A COLAV instance's encounter log")
    refused: dict[str, int] = Field(default_factory=dict, description="Messages it refused, by reason (malformed, "
                                    "foreign_run, wrong_source, replayed)")


class Timing(Block):
    step_wall_p50_ms: float | None = None
    step_wall_p99_ms: float | None = None
    steps_per_s: float | None = None
    deadline_misses: int = Field(0, description="Realtime: barrier members not done with step k when tick k+1 was due")
    barrier_resends: int = 0
    tick_jitter_p50_ms: float | None = Field(None, description="Realtime only")
    tick_jitter_p99_ms: float | None = Field(None, description="Realtime only")
    clock_offset_max_ms: float | None = Field(None, description="The largest |clock offset| of a service to the "
                                              "runner the clock probe measured (services.runtime.probe)")
    clock_probes: int = Field(0, ge=0, description="Clock probes published (at the start, then every 5 s)")


class LinkSummary(Block):
    messages: int
    dropped: int
    loss_ratio: float | None = None
    latency_p50_ms: float | None = None
    latency_p99_ms: float | None = None
    latency_max_ms: float | None = None
    transport_p50_ms: float | None = Field(None, description="Realtime: the transport's own latency")
    transport_p99_ms: float | None = None


class PathSummary(Block):
    """Barycenter path following (thesis fig. 8.5a, 6.23)."""

    max_cross_track_error_m: float
    final_cross_track_error_m: float
    max_along_track_error_m: float
    waypoints_reached: int
    waypoints_total: int


class FormationSummary(Block):
    """Formation keeping (thesis fig. 8.5b)."""

    min_inter_vessel_distance_m: float
    max_inter_vessel_distance_m: float
    max_formation_error_m: float
    final_formation_error_m: float
    desired_cross_track_separation_m: float
    vessels_touched_t_s: float | None = Field(None, description="When two of the formation's hulls first touched "
                                              "(centres within 2 colav.hull_radius_m), None if they never did")


class ObstacleSummary(Block):
    """One obstacle: closest approach and what COLAV decided about it."""

    min_clearance_m: float = Field(description="Obstacle circle to the nearest point of the formation body (hulls "
                                   "and sweep, formation.sweep); negative where they overlapped")
    time_of_min_clearance_s: float
    nearest_part: str = Field(description="Where the minimum clearance was: a vessel's name, or sweep:A-B")
    min_distance_barycenter_m: float = Field(description="Centre to centre")
    min_distance_vessel_m: float = Field(description="Nearest hull centre to obstacle centre")
    colregs: ColregsRole | None = None
    turn: Turn = "none"
    critical_mode: bool = False
    ca_intervals_s: list[tuple[float, float]] = Field(default_factory=list)


class Collision(Block):
    """An obstacle touched the formation body: first contact."""

    obstacle: str
    part: str = Field(description="A vessel's name (its hull), or sweep:A-B (the sweep between A and B)")
    t_s: float
    min_clearance_m: float


class Failure(Block):
    service: str
    reason: str
    detected_at_ns: int | None = Field(None, description="Wall clock (time.time_ns) when the runner knew")
    stop_s: float | None = Field(None, description="From then until every service it started had ended")


class RunSummary(Block):
    """summary.json."""

    scenario: str
    run_id: str
    completed: bool
    mode: Literal["lockstep", "realtime"]
    in_process: bool
    steps: int
    sim_time_s: float
    wall_time_s: float
    real_time_factor: float | None = None
    requested_real_time_factor: float | None = None
    plant: PlantInfo = Field(description="The first vessel's plant")
    plants: dict[str, PlantInfo] = Field(default_factory=dict, description="Every vessel's plant, by vessel")
    services: dict[str, ServiceSummary]
    timing: Timing
    failure: Failure | None = None
    path: PathSummary | None = None
    formation: FormationSummary | None = None
    collision: bool | None = Field(None, description="With obstacles: some obstacle's clearance to the formation "
                                   "body (hulls and sweep) was <= 0")
    collisions: list[Collision] | None = None
    obstacles: dict[str, ObstacleSummary] | None = None
    links: dict[str, LinkSummary] | None = None
    plots: list[str] = Field(default_factory=list)


class SspComponent(Block):
    name: str
    source: str = Field(description="Its FMU in the archive")
    fmi_version: str
    model_name: str


class SspRunSummary(Block):
    """summary.json of `usvcosim ssp run`: an SSP stepped open-loop by the master (fmus.system)."""

    ssp: str = Field(description="The file (or built-in name) as given")
    path: str = Field(description="The SSP file that ran")
    system: str
    ssp_version: str
    components: list[SspComponent]
    step_s: float
    substeps: int
    algorithm: Literal["jacobi", "gauss-seidel"]
    order: list[str]
    steps: int
    sim_time_s: float
    wall_time_s: float
    columns: int = Field(description="Columns of timeseries.csv: t_s and every component output")
    completed: bool
    failure: str | None = None
    notes: list[str] = Field(default_factory=list, description="What the SSD gives that has no effect (a "
                             "parameter that matches no variable)")
