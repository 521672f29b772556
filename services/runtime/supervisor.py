"""The supervisor: watches every service of a run (liveliness tokens, process exits, statuses),
turns the first failure into `RunFailed` naming the service, and runs the stop protocol.

Events from Zenoh's threads go through one queue; the runner's thread (the clock) takes them with
`next_done`, which returns the barrier's `done` messages and raises on any failure.
"""

from __future__ import annotations

import queue
import time
from collections.abc import Mapping
from typing import Any

import zenoh
from pydantic import ValidationError

from usvcosim.contracts import topics
from usvcosim.contracts.messages import (
    Header,
    MalformedMessage,
    PingAnswer,
    RunControl,
    ServiceStatus,
    StepDone,
    StepInProgress,
    encode,
)
from usvcosim.contracts.summary import Failure, ServiceSummary
from usvcosim.services.kinds import decode
from usvcosim.services.runtime import launcher
from usvcosim.services.runtime.session import publisher


class RunFailed(RuntimeError):
    def __init__(self, service: str, reason: str):
        self.service = service
        self.reason = reason
        super().__init__(f"service {service} failed: {reason}")


def reported_done(done: StepDone, procs: Mapping[str, launcher.ServiceProcess]) -> list[str]:
    """Who a `done` reports finished: its service, and those of `also` that share its process (for an
    external service, other external ones: the runner cannot know their processes)."""
    p = procs.get(done.service)
    return [done.service, *(s for s in done.also if (s in p.instances if p is not None else s not in procs))]


class Supervisor:
    def __init__(self, session: zenoh.Session, run_id: str, instances: list[str], step_s: float,
                 router: str | None = None, scenario_digest: str = ""):
        """`router`: the endpoint of the router the runner joined (--connect); losing it fails the run."""
        self.session = session
        self.router = router
        self.scenario_digest = scenario_digest
        self.run_id = run_id
        self.instances = instances
        self.step_s = step_s
        self.procs: dict[str, launcher.ServiceProcess] = {}
        self.events: queue.SimpleQueue[tuple[str, str, Any]] = queue.SimpleQueue()
        self.alive: set[str] = set()
        self.statuses: dict[str, ServiceStatus] = {}
        self.completed_steps = 0  # once every step is done, a service going away is no failure
        self.final_steps = 0
        put = self.events.put
        self._subs = [
            session.liveliness().declare_subscriber(
                topics.alive_pattern(run_id), lambda s: put(("alive", str(s.key_expr), s.kind)), history=True),
            session.declare_subscriber(topics.done_pattern(run_id),
                                       lambda s: put(("done", str(s.key_expr), s.payload.to_bytes()))),
            session.declare_subscriber(topics.status_pattern(run_id),
                                       lambda s: put(("status", str(s.key_expr), s.payload.to_bytes()))),
        ]
        self._control_pub = publisher(session, topics.control(run_id))
        self._seq = 0
        self._last_proc_check = 0.0

    def started(self, proc: launcher.ServiceProcess) -> None:
        for instance in proc.instances:
            self.procs[instance] = proc

    # --- events ------------------------------------------------------------------------------------
    def check_processes(self) -> None:
        """A started process that exited without saying why fails the run (its log's tail as reason)."""
        now = time.monotonic()
        if now - self._last_proc_check < 0.25:
            return
        self._last_proc_check = now
        self._check_router()
        for name, p in self.procs.items():
            code = p.exited()
            if code is not None and name not in self.statuses:
                tail = p.log_tail()
                raise RunFailed(name, f"process exited with code {code}{self.shared(name)}"
                                + (f"; log:\n{tail}" if tail else ""))

    def done_by(self, done: StepDone) -> list[str]:
        return reported_done(done, self.procs)

    def shared(self, name: str) -> str:
        """Who else a failed service's process served (contracts.scenario.Deployment), for the reason."""
        p = self.procs.get(name)
        return f" (the process of {', '.join(p.instances)})" if p is not None and len(p.instances) > 1 else ""

    def _check_router(self) -> None:
        if self.router is not None and not list(self.session.info.routers_zid()):
            raise RunFailed("router", f"lost the Zenoh router at {self.router}")

    def _handle(self, ev: tuple[str, str, Any]) -> StepDone | None:
        kind, key, data = ev
        if kind == "alive":
            inst = topics.instance_from_segment(topics.parse(key).service)
            if data == zenoh.SampleKind.PUT:
                self.alive.add(inst)
            elif inst in self.instances and self.completed_steps < self.final_steps:
                self._check_router()  # every token goes when the router does: name the router, not a service
                status = self._final_status(inst)
                self._check_router()  # under load the session may learn of the router's loss a moment later
                detail = (status.detail if status and status.detail
                          else f"liveliness lost (process died?){self.shared(inst)}")
                raise RunFailed(inst, detail)
            return None
        try:
            msg = decode(topics.parse(key).topic, data)
        except (MalformedMessage, ValueError):
            return None
        if isinstance(msg, ServiceStatus):
            self.statuses[msg.service] = msg
            if msg.scenario and self.scenario_digest and msg.scenario != self.scenario_digest:
                raise RunFailed(msg.service, f"started with another scenario than the runner's (digest {msg.scenario}, "
                                f"the runner's {self.scenario_digest}): give every participant the same scenario "
                                "file and --set")
            if msg.state == "failed":
                raise RunFailed(msg.service, msg.detail or "reported failure")
            return None
        return msg if isinstance(msg, StepDone) else None

    def next_done(self, timeout_s: float) -> StepDone | None:
        """The next `done` (None after timeout_s without one); raises RunFailed on any failure."""
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                self.check_processes()
                return None
            try:
                ev = self.events.get(timeout=remaining)
            except queue.Empty:
                self.check_processes()
                return None
            done = self._handle(ev)
            if done is not None:
                return done

    def _final_status(self, inst: str, wait_s: float = 0.5) -> ServiceStatus | None:
        """A service that failed reports why, then retracts its token; the retraction travels at
        control priority and may overtake the report, so wait a moment for it (a `failed` status of
        any service raises from `_handle`)."""
        deadline = time.monotonic() + wait_s
        while (st := self.statuses.get(inst)) is None or st.state != "failed":
            try:
                ev = self.events.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                break
            if ev[0] == "status":
                self._handle(ev)
        return self.statuses.get(inst)

    def wait_up(self, timeout_s: float) -> None:
        """Until every instance's liveliness token is up (RunFailed naming who is missing)."""
        deadline = time.monotonic() + timeout_s
        while set(self.instances) - self.alive:
            self.check_processes()
            try:
                self._handle(self.events.get(timeout=0.1))
            except queue.Empty:
                pass
            if time.monotonic() > deadline:
                missing = sorted(set(self.instances) - self.alive)
                raise RunFailed(missing[0], f"not up within {timeout_s} s (waiting for {', '.join(missing)})")

    # --- the stop protocol -------------------------------------------------------------------------
    def stop(self, reason: str, grace_s: float = 30.0, progress_timeout_s: float | None = None,
             observers: list[str] | None = None) -> None:
        """Tell every service to stop - or, with `observers`, only those (RunControl scope "observers") -
        and collect the final statuses of those still alive, for up to grace_s - or, with
        `progress_timeout_s`, for as long as some service that has not reported shows it is working on
        (a recorder behind the clock sends a status every second while it drains).

        Observers (the recorder) work through their queue first: the stop reaches them after every
        message of the run, so they have written the last step when they report `stopped`."""
        time.sleep(0.05)
        self._seq += 1
        h = Header(run_id=self.run_id, source="runner", seq=self._seq, step=self.completed_steps,
                   sim_time_s=round(self.completed_steps * self.step_s, 9), sent_ns=time.time_ns())
        self._control_pub.put(encode(RunControl(header=h, command="stop", reason=reason,
                                                completed_steps=self.completed_steps,
                                                scope="all" if observers is None else "observers")))
        start = time.monotonic()
        last_heard = start
        expecting = {i for i in (self.instances if observers is None else observers)
                     if (i not in self.procs or self.procs[i].exited() in (None, 0)) and i in self.alive}

        def settled() -> bool:
            # a process that ended well has sent its final status: it may still be on its way (over a
            # congested link, seconds behind), so it is waited for; one that died has nothing more to say
            return all(i in self.statuses and self.statuses[i].state in ("stopped", "failed")
                       or (i in self.procs and self.procs[i].exited() not in (None, 0)) for i in expecting)

        while not settled():
            now = time.monotonic()
            if now - start >= grace_s or (progress_timeout_s is not None and now - last_heard >= progress_timeout_s):
                return
            try:
                ev = self.events.get(timeout=0.1)
            except queue.Empty:
                continue
            if ev[0] == "status":
                last_heard = time.monotonic()
            try:
                self._handle(ev)
            except RunFailed:
                pass

    def ping(self, names: list[str], timeout_s: float = 0.5) -> dict[str, StepInProgress | None]:
        """Those of `names` whose process answers a ping within timeout_s (the others are frozen, or
        gone), each with the step its core is inside (None: between steps, or an answer not of ours). A
        stalled barrier names the silent ones, then a core that does not return, rather than the
        members merely waiting for their inputs."""
        pending = [(n, self.session.get(topics.ping(self.run_id, n), timeout=timeout_s)) for n in names]
        answered: dict[str, StepInProgress | None] = {}
        for name, replies in pending:
            for reply in replies:
                if reply.ok is not None:
                    try:
                        answered[name] = PingAnswer.model_validate_json(reply.ok.payload.to_bytes()).stepping
                    except ValidationError:  # an external participant with a ping of its own
                        answered[name] = None
        return answered

    def collect(self, wait_s: float = 0.3) -> None:
        """Take the statuses that arrived meanwhile (a service's last words while it was being stopped)."""
        deadline = time.monotonic() + wait_s
        while (remaining := deadline - time.monotonic()) > 0:
            try:
                self._handle(self.events.get(timeout=remaining))
            except queue.Empty:
                return
            except RunFailed:
                pass

    def files_hold(self, name: str, steps: int) -> None:
        """What a service's files hold, read from disk after it ended without reporting `stopped`:
        its summary and the failure that names it say that, not its last status."""
        st = self.statuses.get(name)
        if st is not None and st.state == "stopped":
            return
        if st is None:
            h = Header(run_id=self.run_id, source=name, seq=0, step=steps, sim_time_s=0.0, sent_ns=time.time_ns())
            st = ServiceStatus(header=h, service=name, pid=0, state="failed", detail="never reported how it ended")
        self.statuses[name] = st.model_copy(update={"report": st.report.model_copy(update={"steps": steps})})

    def incomplete(self, observers: list[str]) -> Failure | None:
        """After a completed run: an observer (the recorder) that did not write every completed step and
        close its files fails the run, naming it and what it has (barrier members: the clock saw them
        finish; in realtime they may skip a tick they were too slow for); so does a member the run started
        that did not stop cleanly (its final report never came: a host cut off as the run ended)."""
        for name in observers:
            st = self.statuses.get(name)
            if st is None or st.state != "stopped":
                # a failure it reported after the clock had finished (while it drained its queue) is
                # its reason; the stop protocol collects such statuses without raising
                what = ("never reported how it ended" if st is None else st.detail
                        if st.state == "failed" and st.detail else "did not stop cleanly")
                steps = f"; it had {st.report.steps} of {self.completed_steps} steps" if st else ""
                return Failure(service=name, reason=f"{what}{steps} (its files may be incomplete)")
            if st.report.steps < self.completed_steps:
                return Failure(service=name, reason=f"has {st.report.steps} of {self.completed_steps} steps")
        for name in self.instances:  # a member this run started: its last status is its part of summary.json
            st = self.statuses.get(name)
            if name in observers or name not in self.procs or (st is not None and st.state == "stopped"):
                continue
            what = ("never reported how it ended" if st is None or st.state not in ("failed", "stopped")
                    else st.detail or "failed")
            return Failure(service=name, reason=f"{what} after the last step (its report - steps, links, "
                           "encounters - is not in summary.json)")
        return None

    def service_summaries(self, external: list[str]) -> dict[str, ServiceSummary]:
        """How every service ended, in instance order: one shape for started and external ones."""
        out = {}
        for name in self.instances:
            st = self.statuses.get(name)
            proc = self.procs.get(name)
            out[name] = ServiceSummary(
                pid=proc.pid if proc else (st.pid if st else None), external=name in external,
                exit_code=proc.proc.returncode if proc else None, state=st.state if st else "unknown",
                steps=st.report.steps if st else None, dropped_messages=st.report.dropped_messages if st else None,
                resends=st.report.resends if st else 0, scheduling=st.scheduling or None if st else None,
                detail=st.detail if st and st.state == "failed" and st.detail else None,
                encounters=st.report.encounters if st and st.report.encounters else None,
                refused=dict(st.report.refused) if st else {})
        return out

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
