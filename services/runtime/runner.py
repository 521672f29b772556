"""The runner: wiring only.

`execute` runs a `Plan` (`preflight.plan`: every check of a user's input, before anything starts):
every core in this process (`run_in_process`), or the services as processes on a Zenoh bus the runner
hosts (`run_distributed`: the router with the run's authentication and access control, the
supervisor, a clock); then the results: metrics, plots and summary.json, built once. SIGTERM is
handled like Ctrl-C: the same orderly stop, the summary, exit 143.
"""

from __future__ import annotations

import json
import shutil
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from usvcosim.contracts import topics
from usvcosim.contracts.messages import END_OF_RUN, CoreReport
from usvcosim.contracts.scenario import Scenario
from usvcosim.contracts.scenario_file import scenario_digest, scenario_document
from usvcosim.contracts.summary import Failure, RunSummary, ServiceSummary
from usvcosim.services import kinds
from usvcosim.services.results.summary import Measured, build_summary, write_summary
from usvcosim.services.runtime import launcher
from usvcosim.services.runtime.clocks import LockstepClock, Progress, RealtimeClock, TickSender, frozen_heap
from usvcosim.services.runtime.hosts import hosts_bus
from usvcosim.services.runtime.preflight import Plan, plan
from usvcosim.services.runtime.probe import ClockProbe
from usvcosim.services.runtime.security import BusSecurity, access_control
from usvcosim.services.runtime.session import (
    configure_runtime,
    free_ports,
    peer_config,
    router_config,
    runner_session,
)
from usvcosim.services.runtime.supervisor import RunFailed, Supervisor

#: Once a failure is known, how long the services get to answer the stop, then to exit, then to close
#: their files after SIGTERM, before they are killed. The sum stays inside the 3 s a failed run may take
#: to end (issue 13), with room for the detection itself.
STOP_ON_FAILURE_S = 1.0
EXIT_ON_FAILURE_S = 0.3


class Terminated(KeyboardInterrupt):
    """SIGTERM (what docker and systemd send): stop like Ctrl-C, exit 143."""


@dataclass
class RunResult:
    summary: RunSummary
    out_dir: Path

    @property
    def exit_code(self) -> int:
        f = self.summary.failure
        if self.summary.completed:
            return 0
        if f is not None and f.service == "runner":
            return 143 if f.reason.startswith("terminated") else 130
        return 1


@dataclass
class Outcome:
    """What a run produced, before the results are worked out."""

    run_id: str
    measured: Measured
    services: dict[str, ServiceSummary]
    reports: dict[str, CoreReport]
    failure: Failure | None = None


def _write_scenario(out_dir: Path, resolved: Scenario) -> Path:
    path = out_dir / "scenario.json"
    path.write_text(json.dumps(scenario_document(resolved), indent=2))
    return path


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM raises Terminated in the main thread for the duration (elsewhere: left alone)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def _raise(signum: int, frame: Any) -> None:
        raise Terminated()

    old = signal.signal(signal.SIGTERM, _raise)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _interrupted(exc: KeyboardInterrupt) -> Failure:
    return Failure(service="runner", reason="terminated (SIGTERM)" if isinstance(exc, Terminated) else "interrupted",
                   detected_at_ns=time.time_ns())


# --- in-process ------------------------------------------------------------------------------------

def run_in_process(p: Plan, progress: Progress | None = None) -> Outcome:
    from usvcosim.services.runtime.inprocess import InProcessRun

    _write_scenario(p.out, p.prep.resolved)
    n = p.prep.scenario.simulation.steps
    try:
        run = InProcessRun(p.prep.resolved, p.run_id, p.out, p.observer_processes)
    except RunFailed as exc:  # a core could not be built, an observer process could not start: nothing ran
        return Outcome(p.run_id, Measured(steps=0, wall_s=0.0, step_wall_ns=[]),
                       {exc.service: ServiceSummary(state="failed", steps=0)}, {},
                       Failure(service=exc.service, reason=exc.reason, detected_at_ns=time.time_ns()))
    failure = None
    t0 = time.perf_counter()
    try:
        run.run(n, (lambda k: progress(k, n)) if progress else None)
    except RunFailed as exc:  # a core raised (named by the run), the deadline, an observer process
        failure = Failure(service=exc.service, reason=exc.reason, detected_at_ns=time.time_ns())
    except KeyboardInterrupt as exc:
        failure = _interrupted(exc)
    finally:
        try:
            run.finish()
        except RunFailed as exc:  # an observer process, at the end
            failure = failure or Failure(service=exc.service, reason=exc.reason, detected_at_ns=time.time_ns())
    measured = Measured(steps=len(run.step_wall_ns), wall_s=time.perf_counter() - t0, step_wall_ns=run.step_wall_ns)
    reports = run.reports()
    services = {name: ServiceSummary(state="in-process", steps=r.steps, dropped_messages=r.dropped_messages,
                                     encounters=r.encounters or None) for name, r in reports.items()}
    if failure is not None and failure.service in services:  # as a failed service process is summarised
        services[failure.service] = services[failure.service].model_copy(
            update={"state": "failed", "detail": failure.reason})
    return Outcome(p.run_id, measured, services, reports, failure)


# --- distributed -----------------------------------------------------------------------------------

@dataclass
class HostedBus:
    """The bus a distributed run hosts (or joins, with `--connect`): the runner's session on it, where it
    listens, the run's credentials and each internal service's own listener, the service processes
    started on it, and the private folder (secrets, the services' temporary files) that goes with it."""

    endpoint: str
    security: BusSecurity | None
    listen: dict[str, str]
    private: Path
    session: Any = None
    procs: list[launcher.ServiceProcess] = field(default_factory=list)

    def buses(self, group: tuple[str, ...], started: Sequence[tuple[str, ...]]) -> list[launcher.Bus]:
        """Each service's way onto the bus: its credentials, its listener, and the listeners of the
        services of the processes started before it (its peers)."""
        peers = tuple(self.listen[j] for g in started for j in g if j in self.listen)
        return [launcher.Bus(self.endpoint, self.security.service_file(i) if self.security else None,
                             self.listen.get(i), peers) for i in group]

    def prefix(self, group: tuple[str, ...]) -> list[str]:
        return []  # every process on this host

    def environment(self, group: tuple[str, ...]) -> dict[str, str]:
        return {}

    def info(self) -> dict[str, Any]:
        return {}

    def explain(self, failure: RunFailed) -> RunFailed:
        return failure  # one host: the service named is the one that failed


@contextmanager
def hosted_bus(p: Plan, instances: list[str]) -> Iterator[HostedBus]:
    """The run's Zenoh router in this process with the run's authentication and access control (or a
    session on the router of `--connect`), the runner's liveliness token on it, the external
    participants' credential files; at the end every service process it started is stopped, the
    session closed and the private folder removed, however the run ended."""
    configure_runtime()  # inherited by the services too
    internal = [i for i in instances if i not in p.external]
    ports = free_ports(0 if p.connect else 1 + len(internal))  # one draw: no port twice in a run
    endpoint = p.connect or f"tcp/127.0.0.1:{ports.pop()}"
    private = Path(tempfile.mkdtemp(prefix=f"usvcosim-{p.run_id}-"))  # secrets, the services' temp files
    try:
        security = None if p.connect else BusSecurity.create(private / "secrets", instances, p.external)
        listen = {i: f"tcp/127.0.0.1:{port}" for i, port in zip(internal, ports, strict=True)} if security else {}
        bus = HostedBus(endpoint, security, listen, private)
        if security is not None:
            for i in p.external:
                security.external_file(p.out, i, endpoint)
            config = router_config(endpoint, security.router_auth(),
                                   access_control(p.run_id, kinds.owned_keys(p.prep.scenario, p.run_id)))
        else:
            config = peer_config(endpoint, fail_fast=True)
        try:
            with runner_session(config, p.run_id) as session:
                bus.session = session
                yield bus
        finally:
            launcher.stop_all(bus.procs, grace_s=0.0, term_s=STOP_ON_FAILURE_S)  # none outlives the session
    finally:
        shutil.rmtree(private, ignore_errors=True)


def run_distributed(p: Plan, progress: Progress | None = None) -> Outcome:
    """All services as processes, except the external ones, which join by themselves (a HIL rig, another
    host, a program in another language) with the credentials in <out>/credentials/; `connect` joins
    an existing router instead of hosting one (its own configuration then decides who may speak)."""
    scenario = p.prep.scenario
    sim = scenario.simulation
    scenario_json = _write_scenario(p.out, p.prep.resolved)
    (p.out / "logs").mkdir(exist_ok=True)
    instances = kinds.service_instances(scenario)
    endpoint = ""
    hosts: dict[str, Any] = {}

    def run_info(**state: Any) -> None:
        """run.json, for tools that join the bus; replaced atomically, best effort (a full disk)."""
        tmp = p.out / "run.json.part"
        try:
            tmp.write_text(json.dumps(
                {"run_id": p.run_id, "endpoint": endpoint, "services": instances, "external": list(p.external),
                 "mode": sim.mode, "scenario": str(scenario_json),
                 "credentials": {i: str(p.out / "credentials" / f"{topics.instance_segment(i)}.json")
                                 for i in p.external} if not p.connect else {}, **hosts, **state}, indent=2))
            tmp.replace(p.out / "run.json")
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            print(f"usvcosim: warning: cannot write {p.out / 'run.json'}: {exc.strerror or exc}", file=sys.stderr)

    failure: Failure | None = None
    measured = Measured(steps=0, wall_s=0.0)
    services: dict[str, ServiceSummary] = {}
    reports: dict[str, CoreReport] = {}
    try:
        bus_of = hosts_bus if p.topology is not None else hosted_bus
        with bus_of(p, instances) as bus:
            endpoint = bus.endpoint
            hosts = bus.info()
            router = bus.endpoint if p.topology is not None else p.connect  # one not in this process: watched
            supervisor = Supervisor(bus.session, p.run_id, instances, sim.step_s, router=router,
                                    scenario_digest=scenario_digest(p.prep.resolved))
            supervisor.final_steps = sim.steps
            tick = TickSender(bus.session, p.run_id, sim)
            barrier = kinds.barrier_instances(scenario)
            clock: LockstepClock | RealtimeClock = (
                LockstepClock(tick, supervisor, sim, instances, barrier) if sim.mode == "lockstep"
                else RealtimeClock(tick, supervisor, sim, instances, barrier))
            probe = ClockProbe(bus.session, p.run_id, instances, sim.step_s, lambda: supervisor.completed_steps)
            t0 = time.perf_counter()
            try:
                for n, group in enumerate(p.groups):
                    proc = launcher.start(group, p.run_id, scenario_json, p.out, bus.buses(group, p.groups[:n]),
                                          env={**bus.environment(group), "TMPDIR": str(bus.private)},
                                          prefix=bus.prefix(group))
                    bus.procs.append(proc)
                    supervisor.started(proc)
                run_info(ready=False)
                if p.external:
                    where = f" (credentials in {p.out / 'credentials'})" if bus.security else ""  # --connect: its own
                    print(f"usvcosim: waiting for external {', '.join(p.external)} to join run {p.run_id} at "
                          f"{endpoint}{where}", file=sys.stderr)
                supervisor.wait_up(sim.startup_timeout_s)
                run_info(ready=True)
                probe.start()
                t0 = time.perf_counter()
                with frozen_heap():  # the clock's ticks: no collector pause of tens of ms
                    clock.run(progress)
            except RunFailed as exc:
                exc = bus.explain(exc)
                failure = Failure(service=exc.service, reason=exc.reason, detected_at_ns=time.time_ns())
            except KeyboardInterrupt as exc:
                failure = _interrupted(exc)
            finally:
                probe.stop()
                wall = clock.stats.wall_s if sim.mode == "realtime" and failure is None else time.perf_counter() - t0
                observers = [i for i in instances if kinds.kind_of(i).observer]
                failure = _stop(supervisor, bus.procs, failure, observers, p.out)
                st = clock.stats
                measured = Measured(steps=supervisor.completed_steps, wall_s=wall, step_wall_ns=st.step_wall_ns,
                                    tick_jitter_ns=st.tick_jitter_ns, deadline_misses=st.deadline_misses,
                                    resends=st.resends, clock_offset_max_ms=probe.max_abs_offset_ms,
                                    clock_probes=probe.probes)
                services = supervisor.service_summaries(list(p.external))
                reports = {name: s.report for name, s in supervisor.statuses.items()}
                supervisor.close()
    finally:
        if (p.out / "run.json").exists():
            run_info(ready=False, finished=True)
    return Outcome(p.run_id, measured, services, reports, failure)


def _stop(supervisor: Supervisor, procs: list[launcher.ServiceProcess], failure: Failure | None,
          observers: list[str], out: Path) -> Failure | None:
    """The stop protocol. A completed run stops the observers first and waits for them (the recorder
    works through its queue to the last step while every member stays up to deliver what is still on
    its way; it is named if it stalls), then everyone; once a failure is known, everything that does
    not answer within STOP_ON_FAILURE_S is killed."""
    reason = END_OF_RUN if failure is None else f"{failure.service} failed: {failure.reason}"
    try:
        with sigterm_as_interrupt():
            if failure is None and observers:  # the observers first, while the members still deliver to them
                supervisor.stop(reason, grace_s=120.0, progress_timeout_s=15.0, observers=observers)
            supervisor.stop(reason, grace_s=STOP_ON_FAILURE_S if failure else 120.0,
                            progress_timeout_s=None if failure else 15.0)
    except KeyboardInterrupt as exc:
        failure = failure or _interrupted(exc)
    launcher.stop_all(procs, grace_s=EXIT_ON_FAILURE_S if failure else 5.0, term_s=STOP_ON_FAILURE_S)
    if failure is not None and failure.detected_at_ns is not None:
        failure = failure.model_copy(update={"stop_s": round((time.time_ns() - failure.detected_at_ns) / 1e9, 3)})
    supervisor.collect()
    for name in (o for o in observers if o in supervisor.procs):  # its files are on this host
        if (recorded := kinds.kind_of(name).recorded) is not None and (n := recorded(out)) is not None:
            supervisor.files_hold(name, n)
    if failure is None:
        failure = supervisor.incomplete(observers)
    elif failure.service in observers and (st := supervisor.statuses.get(failure.service)) is not None:
        failure = failure.model_copy(update={"reason": f"{failure.reason}; it recorded {st.report.steps} of "
                                                       f"{supervisor.final_steps} steps"})
    return failure


def with_deadline(progress: Progress | None, timeout_s: float | None) -> Progress | None:
    """`progress`, and a run that is still stepping `timeout_s` of wall time after its first step fails
    (RunFailed from the runner, like any other failure: the files hold what was done)."""
    if timeout_s is None:
        return progress
    state: dict[str, float] = {}

    def check(k: int, n: int) -> None:
        if progress:
            progress(k, n)
        now = time.perf_counter()
        if now - state.setdefault("t0", now) > timeout_s:
            raise RunFailed("runner", f"timed out: still stepping after {timeout_s:g} s of wall time "
                                      f"(step {k} of {n})")

    return check


def execute(p: Plan, progress: Progress | None = None, plots: bool | None = None,
            timeout_s: float | None = None) -> RunResult:
    """Run a plan; writes timeseries.csv, recording.mcap, summary.json, plots/. With `timeout_s`, a run
    still stepping after that much wall time stops as failed (a campaign's runs)."""
    progress = with_deadline(progress, timeout_s)
    if p.overwrite and p.out.exists():
        for child in p.out.iterdir():
            shutil.rmtree(child) if child.is_dir() and not child.is_symlink() else child.unlink()
    p.out.mkdir(parents=True, exist_ok=True)
    with sigterm_as_interrupt():
        outcome = run_in_process(p, progress) if p.in_process else run_distributed(p, progress)
    scenario = p.prep.scenario
    summary = build_summary(scenario, outcome.run_id, p.out, p.prep.plants, outcome.measured, outcome.services,
                            outcome.reports, outcome.failure, p.in_process)
    if (scenario.output.plots if plots is None else plots) and (p.out / "timeseries.csv").exists():
        from usvcosim.services.results.plots import make_plots

        try:  # the summary first: the distance plots shade each obstacle's own CA intervals
            spans = {name: o.ca_intervals_s for name, o in summary.obstacles.items()} if summary.obstacles else None
            summary.plots = [str(path.relative_to(p.out)) for path in make_plots(p.out, scenario, spans)]
        except Exception as exc:  # a plot must never lose a run
            print(f"warning: plotting failed: {exc}", file=sys.stderr)
    try:
        write_summary(p.out, summary)
    except OSError as exc:
        print(f"usvcosim: error: cannot write {p.out / 'summary.json'}: {exc.strerror or exc}", file=sys.stderr)
    return RunResult(summary, p.out)


def run_scenario(scenario: Scenario, out_dir: str | Path, in_process: bool = False,
                 progress: Progress | None = None, plots: bool | None = None,
                 external: list[str] | None = None, connect: str | None = None, run_id: str | None = None,
                 overwrite: bool = False, timeout_s: float | None = None,
                 observer_processes: bool | None = None) -> RunResult:
    """plan, then execute."""
    return execute(plan(scenario, out_dir, in_process=in_process, external=external, connect=connect,
                        run_id=run_id, overwrite=overwrite, observer_processes=observer_processes),
                   progress, plots, timeout_s)
