"""summary.json, built once: what the clock measured, how every service ended and what it reported,
and the metrics of timeseries.csv (contracts.summary.RunSummary)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from usvcosim.contracts.messages import CoreReport
from usvcosim.contracts.plant import PlantFmuInfo
from usvcosim.contracts.scenario import Scenario
from usvcosim.contracts.summary import Failure, PlantInfo, RunSummary, ServiceSummary, Timing
from usvcosim.contracts.topology import primary_colav
from usvcosim.services.algorithms.stats import percentile
from usvcosim.services.results import metrics
from usvcosim.services.results.timeseries import read_timeseries


@dataclass
class Measured:
    """What the clock (or the in-process loop) measured."""

    steps: int
    wall_s: float
    step_wall_ns: Sequence[int] = ()
    tick_jitter_ns: Sequence[int] = ()
    deadline_misses: int = 0
    resends: int = 0
    clock_offset_max_ms: float | None = None
    clock_probes: int = 0


def _ms(values_ns: Sequence[float], q: float) -> float | None:
    p = percentile(values_ns, q)
    return None if p is None else round(p / 1e6, 4)


def timing(m: Measured, mode: str) -> Timing:
    jitter = [abs(j) for j in m.tick_jitter_ns]
    return Timing(step_wall_p50_ms=_ms(m.step_wall_ns, 50), step_wall_p99_ms=_ms(m.step_wall_ns, 99),
                  steps_per_s=round(m.steps / m.wall_s, 1) if m.wall_s > 0 else None,
                  deadline_misses=m.deadline_misses, barrier_resends=m.resends,
                  tick_jitter_p50_ms=_ms(jitter, 50) if mode == "realtime" else None,
                  tick_jitter_p99_ms=_ms(jitter, 99) if mode == "realtime" else None,
                  clock_offset_max_ms=m.clock_offset_max_ms, clock_probes=m.clock_probes)


def plant_infos(scenario: Scenario, plants: Mapping[str, PlantFmuInfo]) -> dict[str, PlantInfo]:
    return {v: PlantInfo(fmu=scenario.plant_of(v).fmu, path=p.path, fmi_version=p.fmi_version,
                         model_name=p.model_name, kind=p.kind, interface=p.level, components=list(p.components))
            for v, p in plants.items()}


def build_summary(scenario: Scenario, run_id: str, out_dir: Path, plants: Mapping[str, PlantFmuInfo],
                  measured: Measured, services: Mapping[str, ServiceSummary], reports: Mapping[str, CoreReport],
                  failure: Failure | None, in_process: bool) -> RunSummary:
    """The run's summary: `reports` are the services' own (CoreReport), `services` how each ended; its
    `plots` are the runner's to fill in (the plots are drawn from it)."""
    sim = scenario.simulation
    mode = "lockstep" if in_process else sim.mode
    sim_time = round(measured.steps * sim.step_s, 9)
    summary = RunSummary(
        scenario=scenario.name, run_id=run_id, completed=failure is None and measured.steps == sim.steps,
        mode=mode, in_process=in_process, steps=measured.steps, sim_time_s=sim_time,
        wall_time_s=round(measured.wall_s, 4),
        real_time_factor=round(sim_time / measured.wall_s, 3) if measured.wall_s > 0 else None,
        requested_real_time_factor=sim.real_time_factor if mode == "realtime" else None,
        plant=next(iter(plant_infos(scenario, plants).values())), plants=plant_infos(scenario, plants),
        services=dict(services), timing=timing(measured, mode), failure=failure,
        links=metrics.links(list(reports.values())))
    csv = out_dir / "timeseries.csv"
    if csv.exists() and csv.stat().st_size > 0:  # empty: the recorder died before its header
        d = read_timeseries(csv)
        summary.path, summary.formation = metrics.path_and_formation(d, scenario)
        colav = primary_colav(scenario)
        encounters = reports[colav].encounters if colav and colav in reports else []
        summary.collision, summary.collisions, summary.obstacles = metrics.obstacles(d, scenario, encounters)
    return summary


def write_summary(out_dir: str | Path, summary: RunSummary) -> Path:
    """summary.json, replaced atomically."""
    path = Path(out_dir) / "summary.json"
    tmp = path.with_suffix(".json.part")
    try:
        tmp.write_text(summary.model_dump_json(indent=2) + "\n")
        tmp.replace(path)
    except OSError:
        tmp.unlink(missing_ok=True)  # never an empty .part beside the old summary
        raise
    return path
