"""The runner: wiring only. Prepares the scenario (every kind's check, nothing started before it
passes), then either runs every core in this process (`run_in_process`) or hosts the Zenoh router,
starts every service as its own process and runs a clock under the supervisor (`run_distributed`);
then the results: metrics, plots and summary.json, built once.
"""

from __future__ import annotations

import json
import sys
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

import zenoh

from usvcosim.contracts import topics
from usvcosim.contracts.plant import PlantFmuInfo, check_plant_fmu
from usvcosim.contracts.scenario import Scenario, scenario_document
from usvcosim.contracts.summary import Failure, RunSummary, ServiceSummary
from usvcosim.services import kinds
from usvcosim.services.results.summary import Measured, build_summary, write_summary
from usvcosim.services.runtime import launcher
from usvcosim.services.runtime.clocks import LockstepClock, Progress, RealtimeClock, TickSender
from usvcosim.services.runtime.session import configure_runtime, free_port, peer_config, router_config
from usvcosim.services.runtime.supervisor import RunFailed, Supervisor


@dataclass
class RunResult:
    summary: RunSummary
    out_dir: Path

    @property
    def exit_code(self) -> int:
        if self.summary.completed:
            return 0
        return 130 if self.summary.failure is not None and self.summary.failure.service == "runner" else 1


@dataclass(frozen=True)
class Prepared:
    """A scenario checked by every kind: `resolved` is what the services load (the FMU's path)."""

    scenario: Scenario
    resolved: Scenario
    plant: PlantFmuInfo


def make_run_id(name: str) -> str:
    safe = "".join(c if c.isalnum() or c in "-_" else "-" for c in name)[:40] or "run"
    return f"{safe}-{uuid.uuid4().hex[:8]}"


def prepare(scenario: Scenario) -> Prepared:
    """Every kind's check before anything starts (the plant's FMU built if needed and checked)."""
    resolved = kinds.prepare(scenario)
    return Prepared(scenario, resolved, check_plant_fmu(resolved.plant.fmu))


def _write_scenario(out_dir: Path, resolved: Scenario) -> Path:
    path = out_dir / "scenario.json"
    path.write_text(json.dumps(scenario_document(resolved), indent=2))
    return path


# --- in-process ------------------------------------------------------------------------------------

def run_in_process(prep: Prepared, out_dir: Path, progress: Progress | None = None
                   ) -> tuple[Measured, dict[str, ServiceSummary], dict, Failure | None, str]:
    from usvcosim.services.runtime.inprocess import InProcessRun

    run_id = make_run_id(prep.scenario.name)
    _write_scenario(out_dir, prep.resolved)
    n = prep.scenario.simulation.steps
    run = InProcessRun(prep.resolved, run_id, out_dir)
    failure = None
    t0 = time.perf_counter()
    try:
        run.run(n, (lambda k: progress(k, n)) if progress else None)
    except KeyboardInterrupt:
        failure = Failure(service="runner", reason="interrupted")
    except Exception as exc:  # a core raised: name it
        failure = Failure(service="in-process", reason=f"{type(exc).__name__}: {exc}")
    finally:
        run.finish()
    measured = Measured(steps=len(run.step_wall_ns), wall_s=time.perf_counter() - t0, step_wall_ns=run.step_wall_ns)
    reports = run.reports()
    services = {name: ServiceSummary(state="in-process", steps=r.steps, dropped_messages=r.dropped_messages,
                                     encounters=r.encounters or None) for name, r in reports.items()}
    return measured, services, reports, failure, run_id


# --- distributed -----------------------------------------------------------------------------------

def run_distributed(prep: Prepared, out_dir: Path, progress: Progress | None = None,
                    external: list[str] | None = None, connect: str | None = None, run_id: str | None = None
                    ) -> tuple[Measured, dict[str, ServiceSummary], dict, Failure | None, str]:
    """All services as processes, except `external` ones, which must join by themselves (a HIL rig,
    another host, a program in another language); `connect` uses an existing Zenoh router instead of
    hosting one."""
    scenario = prep.scenario
    sim = scenario.simulation
    run_id = run_id or make_run_id(scenario.name)
    scenario_json = _write_scenario(out_dir, prep.resolved)
    (out_dir / "logs").mkdir(exist_ok=True)
    configure_runtime()  # inherited by the services too
    endpoint = connect or f"tcp/127.0.0.1:{free_port()}"
    instances = kinds.service_instances(scenario)
    external = sorted(set(instances) if external and "all" in external else set(external or []))
    unknown = sorted(set(external) - set(instances))
    if unknown:
        raise ValueError(f"--external {', '.join(unknown)}: not a service of this scenario ({', '.join(instances)})")

    def run_info(ready: bool) -> None:
        tmp = out_dir / "run.json.part"
        tmp.write_text(json.dumps(
            {"run_id": run_id, "endpoint": endpoint, "services": instances, "external": external, "mode": sim.mode,
             "scenario": str(scenario_json), "ready": ready}, indent=2))
        tmp.replace(out_dir / "run.json")

    failure: Failure | None = None
    procs: list[launcher.ServiceProcess] = []
    measured = Measured(steps=0, wall_s=0.0)
    with zenoh.open(peer_config(endpoint) if connect else router_config(endpoint)) as session:
        token = session.liveliness().declare_token(topics.alive(run_id, "runner"))
        supervisor = Supervisor(session, run_id, instances, sim.step_s)
        supervisor.final_steps = sim.steps
        tick = TickSender(session, run_id, sim)
        clock: LockstepClock | RealtimeClock = (
            LockstepClock(tick, supervisor, sim, instances, kinds.barrier_instances(scenario))
            if sim.mode == "lockstep" else RealtimeClock(tick, supervisor, sim, kinds.barrier_instances(scenario)))
        t0 = time.perf_counter()
        try:
            for inst in instances:
                if inst not in external:
                    proc = launcher.start(inst, endpoint, run_id, scenario_json, out_dir)
                    procs.append(proc)
                    supervisor.started(proc)
            run_info(ready=False)
            if external:
                print(f"usvcosim: waiting for external {', '.join(external)} to join run {run_id} at {endpoint}",
                      file=sys.stderr)
            supervisor.wait_up(sim.startup_timeout_s)
            run_info(ready=True)
            t0 = time.perf_counter()
            clock.run(progress)
        except RunFailed as exc:
            failure = Failure(service=exc.service, reason=exc.reason)
        except KeyboardInterrupt:
            failure = Failure(service="runner", reason="interrupted")
        finally:
            wall = clock.stats.wall_s if sim.mode == "realtime" and failure is None else time.perf_counter() - t0
            supervisor.stop(reason="end of run" if failure is None else f"{failure.service} failed: {failure.reason}")
            launcher.stop_all(procs)
            st = clock.stats
            measured = Measured(steps=st.steps_done, wall_s=wall, step_wall_ns=st.step_wall_ns,
                                tick_jitter_ns=st.tick_jitter_ns, deadline_misses=st.deadline_misses,
                                resends=st.resends)
            services = supervisor.service_summaries(external)
            reports = {name: s.report for name, s in supervisor.statuses.items()}
            supervisor.close()
            token.undeclare()
    return measured, services, reports, failure, run_id


def run_scenario(scenario: Scenario, out_dir: str | Path, in_process: bool = False,
                 progress: Progress | None = None, plots: bool | None = None,
                 external: list[str] | None = None, connect: str | None = None, run_id: str | None = None
                 ) -> RunResult:
    """Run a validated scenario; writes timeseries.csv, recording.mcap, summary.json, plots/."""
    out = Path(out_dir)
    if in_process and scenario.simulation.mode != "lockstep":
        raise ValueError("--in-process runs lockstep only (realtime needs real transport)")
    prep = prepare(scenario)
    out.mkdir(parents=True, exist_ok=True)
    if in_process:
        measured, services, reports, failure, run_id = run_in_process(prep, out, progress)
    else:
        measured, services, reports, failure, run_id = run_distributed(prep, out, progress, external, connect,
                                                                       run_id)
    made: list[str] = []
    if (scenario.output.plots if plots is None else plots) and (out / "timeseries.csv").exists():
        from usvcosim.services.results.plots import make_plots

        try:
            made = [str(p.relative_to(out)) for p in make_plots(out, scenario)]
        except Exception as exc:
            print(f"warning: plotting failed: {exc}", file=sys.stderr)
    summary = build_summary(scenario, run_id, out, prep.plant, measured, services, reports, failure, in_process,
                            made)
    write_summary(out, summary)
    return RunResult(summary, out)
