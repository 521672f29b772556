"""The runner: checks the scenario and FMU, hosts the Zenoh router and the master clock, starts
every service as its own process, watches their liveliness, and writes summary.json.

Lockstep: once every barrier member has reported `done` for step r (every report_every-th step N),
the clock lets steps up to r + 2N - 1 run (N = 1: step k only after k-1 is reported); a service
that dies (liveliness lost, process exit, `failed` status) or stays silent for barrier_timeout_s
ends the run with its name. Realtime: ticks are paced to the wall clock x real_time_factor; tick
jitter and deadline misses (a service not done with step k when tick k+1 is due) are measured.
"""

from __future__ import annotations

import json
import math
import queue
import sys
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from contracts import topics
from contracts.messages import (
    ClockTick,
    Header,
    MalformedMessage,
    RunControl,
    RunSummary,
    ServiceStatus,
    StepDone,
    decode,
    encode,
)
from contracts.plant import PlantFmuInfo, check_plant_fmu
from contracts.scenario import Scenario, scenario_document
from services.recorder.writer import write_summary
from services.runtime import launcher
from services.runtime.factory import barrier_instances, service_instances
from services.runtime.zenoh_session import configure_runtime, free_port, peer_config, publisher, router_config


class RunFailed(RuntimeError):
    def __init__(self, service: str, reason: str):
        self.service = service
        self.reason = reason
        super().__init__(f"service {service} failed: {reason}")


@dataclass
class RunResult:
    summary: dict[str, Any]
    out_dir: Path

    @property
    def exit_code(self) -> int:
        if self.summary["completed"]:
            return 0
        return 130 if self.summary.get("failure", {}).get("service") == "runner" else 1


@dataclass
class ClockStats:
    step_wall_ns: list[int] = field(default_factory=list)
    tick_jitter_ns: list[int] = field(default_factory=list)
    deadline_misses: int = 0
    resends: int = 0


def make_run_id(name: str) -> str:
    safe = "".join(c if c.isalnum() or c in "-_" else "-" for c in name)[:40] or "run"
    return f"{safe}-{uuid.uuid4().hex[:8]}"


def percentile_ms(values_ns: list[int], q: float) -> float | None:
    if not values_ns:
        return None
    s = sorted(values_ns)
    idx = min(len(s) - 1, max(0, math.ceil(q / 100.0 * len(s)) - 1))
    return round(s[idx] / 1e6, 4)


def prepare_plant(scenario: Scenario) -> tuple[Path, PlantFmuInfo]:
    """Resolve (building a built-in if missing) and check the plant FMU before anything starts."""
    path = scenario.fmu_path()
    return path, check_plant_fmu(path)


def _summary(scenario: Scenario, run_id: str, mode: str, info: PlantFmuInfo, steps: int, wall_s: float,
             stats: ClockStats, services: dict[str, dict[str, Any]], failure: RunFailed | None,
             in_process: bool) -> dict[str, Any]:
    sim_time = round(steps * scenario.simulation.step_s, 9)
    timing: dict[str, Any] = {
        "step_wall_p50_ms": percentile_ms(stats.step_wall_ns, 50),
        "step_wall_p99_ms": percentile_ms(stats.step_wall_ns, 99),
        "deadline_misses": stats.deadline_misses,
        "barrier_resends": stats.resends,
        "steps_per_s": round(steps / wall_s, 1) if wall_s > 0 else None,
    }
    if mode == "realtime":
        timing["tick_jitter_p50_ms"] = percentile_ms([abs(j) for j in stats.tick_jitter_ns], 50)
        timing["tick_jitter_p99_ms"] = percentile_ms([abs(j) for j in stats.tick_jitter_ns], 99)
    out: dict[str, Any] = {
        "scenario": scenario.name,
        "run_id": run_id,
        "completed": failure is None and steps == scenario.simulation.steps,
        "mode": mode,
        "in_process": in_process,
        "steps": steps,
        "sim_time_s": sim_time,
        "wall_time_s": round(wall_s, 4),
        "real_time_factor": round(sim_time / wall_s, 3) if wall_s > 0 else None,
        "requested_real_time_factor": scenario.simulation.real_time_factor if mode == "realtime" else None,
        "plant": {"fmu": scenario.plant.fmu, "path": info.path, "fmi_version": info.fmi_version,
                  "model_name": info.model_name},
        "services": services,
        "timing": timing,
    }
    if failure is not None:
        out["failure"] = {"service": failure.service, "reason": failure.reason}
    return out


# --- in-process ------------------------------------------------------------------------------------

def run_in_process(scenario: Scenario, out_dir: Path, progress: Callable[[int, int], None] | None = None
                   ) -> RunResult:
    from services.runtime.inprocess import InProcessRun

    fmu_path, info = prepare_plant(scenario)
    run_id = make_run_id(scenario.name)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "scenario.json").write_text(json.dumps(scenario_document(scenario), indent=2))
    n = scenario.simulation.steps
    run = InProcessRun(scenario, run_id, out_dir, str(fmu_path))
    failure = None
    steps = 0
    t0 = time.perf_counter()
    try:
        steps = run.run(n, (lambda k: progress(k, n)) if progress else None)
    except KeyboardInterrupt:
        failure = RunFailed("runner", "interrupted")
        steps = len(run.step_wall_ns)
    except Exception as exc:  # a core raised: name it
        failure = RunFailed("in-process", f"{type(exc).__name__}: {exc}")
        steps = len(run.step_wall_ns)
    finally:
        run.finish()
    wall = time.perf_counter() - t0
    services = {c.instance: {"pid": None, "steps": c.counters.steps, "errors": c.counters.errors,
                             "dropped_messages": c.counters.dropped_messages,
                             **({"stats": c.counters.extra} if c.counters.extra else {})} for c in run.cores}
    stats = ClockStats(step_wall_ns=run.step_wall_ns)
    summary = _summary(scenario, run_id, "lockstep", info, steps, wall, stats, services, failure, True)
    write_summary(out_dir, summary)
    return RunResult(summary, out_dir)


# --- distributed -----------------------------------------------------------------------------------

class _Clock:
    """Master clock and supervisor inside the runner's router session."""

    def __init__(self, session: zenoh.Session, scenario: Scenario, run_id: str, instances: list[str],
                 procs: list[launcher.ServiceProcess]):
        self.session = session
        self.scenario = scenario
        self.run_id = run_id
        self.instances = instances
        self.barrier = barrier_instances(scenario)
        self.procs = {p.instance: p for p in procs}
        self.events: queue.SimpleQueue = queue.SimpleQueue()
        self.alive: set[str] = set()
        self.statuses: dict[str, ServiceStatus] = {}
        self.stats = ClockStats()
        self.steps_done = 0
        self.resends = 0
        put = self.events.put
        self._subs = [
            session.liveliness().declare_subscriber(
                topics.alive_pattern(run_id), lambda s: put(("alive", str(s.key_expr), s.kind)), history=True),
            session.declare_subscriber(topics.done_pattern(run_id),
                                       lambda s: put(("done", str(s.key_expr), s.payload.to_bytes()))),
            session.declare_subscriber(topics.status_pattern(run_id),
                                       lambda s: put(("status", str(s.key_expr), s.payload.to_bytes()))),
        ]
        self.tick_pub = publisher(session, topics.tick(run_id))
        self.control_pub = publisher(session, topics.control(run_id))
        self.summary_pub = publisher(session, topics.summary(run_id))
        self._seq = 0
        self._last_proc_check = 0.0

    def _header(self, step: int) -> Header:
        self._seq += 1
        return Header(run_id=self.run_id, source="clock", seq=self._seq, step=step,
                      sim_time_s=round(step * self.scenario.simulation.step_s, 9), sent_ns=time.time_ns())

    def _instance_of(self, key: str) -> str:
        return topics.instance_from_segment(topics.parse(key).service)

    def _check_processes(self) -> None:
        now = time.monotonic()
        if now - self._last_proc_check < 0.25:
            return
        self._last_proc_check = now
        for name, p in self.procs.items():
            code = p.exited()
            if code is not None and name not in self.statuses:
                tail = p.log_tail()
                raise RunFailed(name, f"process exited with code {code}" + (f"; log:\n{tail}" if tail else ""))

    def handle(self, ev: tuple) -> StepDone | None:
        kind, key, data = ev
        if kind == "alive":
            inst = self._instance_of(key)
            if data == zenoh.SampleKind.PUT:
                self.alive.add(inst)
            elif inst in self.instances and self.steps_done < self.scenario.simulation.steps:
                status = self._final_status(inst)
                detail = status.detail if status and status.detail else "liveliness lost (process died?)"
                raise RunFailed(inst, detail)
            return None
        try:
            msg = decode(topics.parse(key).topic, data)
        except (MalformedMessage, ValueError):
            return None
        if isinstance(msg, ServiceStatus):
            self.statuses[msg.service] = msg
            if msg.state == "failed":
                raise RunFailed(msg.service, msg.detail or "reported failure")
            return None
        return msg if isinstance(msg, StepDone) else None

    def _final_status(self, inst: str, wait_s: float = 0.5) -> ServiceStatus | None:
        """A service that failed reports why, then retracts its token; the retraction travels at
        control priority and may overtake the report, so wait a moment for it (a `failed` status of
        any service raises from `handle`)."""
        deadline = time.monotonic() + wait_s
        while (st := self.statuses.get(inst)) is None or st.state != "failed":
            try:
                ev = self.events.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                break
            if ev[0] == "status":
                self.handle(ev)
        return self.statuses.get(inst)

    def wait_up(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while set(self.instances) - self.alive:
            self._check_processes()
            try:
                self.handle(self.events.get(timeout=0.1))
            except queue.Empty:
                pass
            if time.monotonic() > deadline:
                missing = sorted(set(self.instances) - self.alive)
                raise RunFailed(missing[0], f"not up within {timeout_s} s (waiting for {', '.join(missing)})")

    def tick(self, k: int, mode: str, final: int, horizon: int, report_every: int = 1, resend: bool = False
             ) -> None:
        self.tick_pub.put(encode(ClockTick(header=self._header(k), mode=mode, final_step=final, horizon=horizon,
                                           report_every=report_every, resend=resend)))

    def lockstep(self, progress: Callable[[int, int], None] | None) -> None:
        """Confirm every `report_every`-th step N; services may run up to 2N - 1 steps past the last
        confirmed one, gated only by their stamped inputs, so the clock is off the plant/controller loop
        (N = 1: step k is issued only when every barrier member has reported step k-1)."""
        n = self.scenario.simulation.steps
        final = n - 1
        every = self.scenario.simulation.report_every
        timeout = self.scenario.simulation.barrier_timeout_s
        early: dict[int, set[str]] = {}  # dones for a later report step than the one awaited
        confirmed, horizon, target = -1, 0, 0  # step 0 alone first, with the observers too (see below)
        t_prev = time.perf_counter_ns()
        while confirmed < final:
            self.tick(max(confirmed, 0), "lockstep", final, horizon, every)
            # step 0 waits for the observers too: their done proves every publisher reaches them (a
            # message sent before a route existed is re-sent below); later steps need only the barrier
            members = self.instances if target == 0 else self.barrier
            waiting = set(members) - early.pop(target, set())
            deadline = time.monotonic() + timeout
            while waiting:
                try:
                    ev = self.events.get(timeout=0.5)
                except queue.Empty:
                    self._check_processes()
                    # a stall: a message may have been lost while peer routes were still forming; ask
                    # everyone to publish again from the last confirmed step on, receivers keep one per stamp
                    self.tick(max(confirmed, 0), "lockstep", final, horizon, every, resend=True)
                    self.resends += 1
                    if time.monotonic() > deadline:
                        raise RunFailed(sorted(waiting)[0], f"no answer to step {target} within {timeout} s "
                                        "(lockstep barrier timeout)") from None
                    continue
                done = self.handle(ev)
                if done is not None:
                    if done.header.step == target:
                        waiting.discard(done.service)
                    elif done.header.step > target and ClockTick.is_report_step(done.header.step, every, final):
                        early.setdefault(done.header.step, set()).add(done.service)
            now = time.perf_counter_ns()
            window = target - confirmed
            self.stats.step_wall_ns.extend([(now - t_prev) // window] * window)  # mean step wall per window
            t_prev = now
            confirmed = target
            self.steps_done = confirmed + 1
            target = min(final, (confirmed // every + 1) * every)  # the next step with is_report_step
            horizon = min(final, confirmed + 2 * every - 1)  # report_every = 1: step k after k-1 is confirmed
            if progress:
                progress(self.steps_done, n)

    def realtime(self, progress: Callable[[int, int], None] | None) -> None:
        sim = self.scenario.simulation
        n = sim.steps
        period = sim.step_s / sim.real_time_factor
        outstanding: dict[int, set[str]] = {}
        sent_at: dict[int, int] = {}
        start = time.perf_counter() + 0.05

        def drain(until: float) -> None:
            while True:
                remaining = until - time.perf_counter()
                if remaining <= 0:
                    return
                try:
                    ev = self.events.get(timeout=min(remaining, 0.5))
                except queue.Empty:
                    self._check_processes()
                    continue
                done = self.handle(ev)
                if done is not None and done.header.step in outstanding:
                    waiting = outstanding[done.header.step]
                    waiting.discard(done.service)
                    if not waiting:
                        s = done.header.step
                        self.stats.step_wall_ns.append(time.perf_counter_ns() - sent_at[s])
                        del outstanding[s]

        for k in range(n):
            target = start + k * period
            drain(target - 0.0005)
            while time.perf_counter() < target:  # spin the last half millisecond
                pass
            now = time.perf_counter()
            self.stats.tick_jitter_ns.append(int((now - target) * 1e9))
            for s in [s for s in outstanding if s < k]:
                self.stats.deadline_misses += len(outstanding.pop(s))
            sent_at[k] = time.perf_counter_ns()
            self.tick(k, "realtime", n - 1, k)
            outstanding[k] = set(self.barrier)
            self.steps_done = k + 1
            if progress:
                progress(k + 1, n)
        end = start + n * period
        drain(end)
        self.realtime_wall_s = time.perf_counter() - start
        drain(time.perf_counter() + 0.5)
        self.stats.deadline_misses += sum(len(w) for w in outstanding.values())

    def stop(self, reason: str, grace_s: float = 30.0) -> None:
        """Tell every service to stop and collect the final statuses of those still alive.

        Observers (the recorder) work through their queue first: the stop reaches them after every
        message of the run, so they have written the last step when they report `stopped`."""
        time.sleep(0.05)
        self.control_pub.put(encode(RunControl(header=self._header(self.steps_done), command="stop",
                                               reason=reason, completed_steps=self.steps_done)))
        deadline = time.monotonic() + grace_s
        expecting = {i for i in self.instances if i not in self.procs or self.procs[i].exited() is None}
        expecting = {i for i in expecting if i in self.alive}

        def settled() -> bool:
            return all(i in self.statuses and self.statuses[i].state in ("stopped", "failed")
                       or (i in self.procs and self.procs[i].exited() is not None) for i in expecting)

        while not settled() and time.monotonic() < deadline:
            try:
                self.handle(self.events.get(timeout=0.1))
            except (queue.Empty, RunFailed):
                pass

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()


def run_distributed(scenario: Scenario, out_dir: Path, progress: Callable[[int, int], None] | None = None,
                    external: list[str] | None = None, connect: str | None = None, run_id: str | None = None
                    ) -> RunResult:
    """All services as processes, except `external` ones, which must join by themselves (a HIL rig,
    another host, a program in another language); `connect` uses an existing Zenoh router instead
    of hosting one."""
    fmu_path, info = prepare_plant(scenario)
    mode = scenario.simulation.mode
    run_id = run_id or make_run_id(scenario.name)
    out_dir.mkdir(parents=True, exist_ok=True)
    scenario_json = out_dir / "scenario.json"
    doc = scenario_document(scenario)
    doc["plant"]["fmu"] = str(fmu_path)  # services load the checked file, never rebuild it
    scenario_json.write_text(json.dumps(doc, indent=2))
    (out_dir / "logs").mkdir(exist_ok=True)
    configure_runtime()  # inherited by the services too
    endpoint = connect or f"tcp/127.0.0.1:{free_port()}"
    instances = service_instances(scenario)
    external = sorted(set(instances) if external and "all" in external else set(external or []))
    unknown = sorted(set(external) - set(instances))
    if unknown:
        raise ValueError(f"--external {', '.join(unknown)}: not a service of this scenario "
                         f"({', '.join(instances)})")
    failure: RunFailed | None = None
    procs: list[launcher.ServiceProcess] = []
    t0 = time.perf_counter()
    wall = 0.0
    config = peer_config(endpoint) if connect else router_config(endpoint)

    def run_info(ready: bool) -> None:
        tmp = out_dir / "run.json.part"
        tmp.write_text(json.dumps(
            {"run_id": run_id, "endpoint": endpoint, "services": instances, "external": external, "mode": mode,
             "scenario": str(scenario_json), "ready": ready}, indent=2))
        tmp.replace(out_dir / "run.json")

    with zenoh.open(config) as session:
        token = session.liveliness().declare_token(topics.alive(run_id, "runner"))
        clock = _Clock(session, scenario, run_id, instances, procs)
        try:
            for inst in instances:
                if inst not in external:
                    procs.append(launcher.start(inst, endpoint, run_id, scenario_json, out_dir))
            clock.procs = {p.instance: p for p in procs}
            run_info(ready=False)
            if external:
                print(f"usvcosim: waiting for external {', '.join(external)} to join run {run_id} at {endpoint}",
                      file=sys.stderr)
            clock.wait_up(scenario.simulation.startup_timeout_s)
            run_info(ready=True)
            t0 = time.perf_counter()
            if mode == "lockstep":
                clock.lockstep(progress)
                wall = time.perf_counter() - t0
            else:
                clock.realtime(progress)
                wall = clock.realtime_wall_s
        except RunFailed as exc:
            failure = exc
            wall = time.perf_counter() - t0
        except KeyboardInterrupt:
            failure = RunFailed("runner", "interrupted")
            wall = time.perf_counter() - t0
        finally:
            clock.stop(reason="end of run" if failure is None else str(failure))
            launcher.stop_all(procs)
            services: dict[str, dict[str, Any]] = {}
            for name in external:
                st = clock.statuses.get(name)
                services[name] = {"external": True, "pid": st.pid if st else None,
                                  "state": st.state if st else "unknown", "steps": st.steps if st else None,
                                  "errors": st.errors if st else None,
                                  "dropped_messages": st.dropped_messages if st else None}
            for p in procs:
                st = clock.statuses.get(p.instance)
                services[p.instance] = {
                    "pid": p.pid, "exit_code": p.proc.returncode,
                    "state": st.state if st else "unknown",
                    "steps": st.steps if st else None, "errors": st.errors if st else None,
                    "dropped_messages": st.dropped_messages if st else None,
                }
                if st and st.detail and st.state == "failed":
                    services[p.instance]["detail"] = st.detail
                if st and st.stats:
                    services[p.instance]["stats"] = st.stats
            clock.stats.resends = clock.resends
            summary = _summary(scenario, run_id, mode, info, clock.steps_done, wall, clock.stats, services,
                               failure, False)
            summary_msg = RunSummary(header=clock._header(clock.steps_done), summary=summary)
            clock.summary_pub.put(encode(summary_msg))
            write_summary(out_dir, summary)
            clock.close()
            token.undeclare()
    return RunResult(summary, out_dir)


def run_scenario(scenario: Scenario, out_dir: str | Path, in_process: bool = False,
                 progress: Callable[[int, int], None] | None = None, plots: bool | None = None,
                 external: list[str] | None = None, connect: str | None = None, run_id: str | None = None
                 ) -> RunResult:
    """Run a validated scenario; writes timeseries.csv, recording.mcap, summary.json, plots/."""
    out = Path(out_dir)
    if in_process:
        if scenario.simulation.mode != "lockstep":
            raise ValueError("--in-process runs lockstep only (realtime needs real transport)")
        result = run_in_process(scenario, out, progress)
    else:
        result = run_distributed(scenario, out, progress, external, connect, run_id)
    from services.metrics import run_metrics

    result.summary.update(run_metrics(out, scenario, result.summary))
    write_summary(out, result.summary)
    if (scenario.output.plots if plots is None else plots) and (out / "timeseries.csv").exists():
        from services.plots import make_plots

        try:
            result.summary["plots"] = [str(p.relative_to(out)) for p in make_plots(out, scenario)]
        except Exception as exc:  # noqa: BLE001 (a plot must never lose a run)
            print(f"warning: plotting failed: {exc}", file=sys.stderr)
        write_summary(out, result.summary)
    return result
