"""The Zenoh adapter around a core: transport only. Samples in -> decode -> the step gate decides
what may run -> core.step -> encode -> publish; `done` on the report steps; the status at the end.
A malformed or foreign message is dropped, counted and logged; the service goes on.

Threads: a barrier member (on the plant/controller loop) handles every sample inside the Zenoh
callback, under one lock, and steps right there: handing it to the main thread cost a second
thread wake-up per message (~80 µs of CPU here). An observer (the recorder) is off that loop: its
samples wait in Zenoh FIFO channels, which its main thread drains every OBSERVER_POLL_S, so no
Python runs per message on Zenoh's threads. The main thread waits for the end, a failure, the idle
timeout, and (realtime) the release times of link-delayed messages. Services sharing a process
share their lock and hand each other their messages through services.runtime.colocated.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
from typing import Any

import zenoh

from usvcosim.contracts import topics
from usvcosim.contracts.messages import (
    ClockTick,
    CoreReport,
    MalformedMessage,
    Message,
    PingAnswer,
    RunControl,
    ServiceState,
    ServiceStatus,
    StepDone,
    StepInProgress,
    encode,
)
from usvcosim.services.core import Core, Outputs
from usvcosim.services.kinds import decode
from usvcosim.services.runtime import priority
from usvcosim.services.runtime.admission import Admission
from usvcosim.services.runtime.colocated import Colocated
from usvcosim.services.runtime.faults import Faults
from usvcosim.services.runtime.gate import StepGate
from usvcosim.services.runtime.links import HeldMessages
from usvcosim.services.runtime.session import publisher
from usvcosim.services.runtime.telemetry import StepTelemetry

log = logging.getLogger("usvcosim.service")

OBSERVER_POLL_S = 0.005
OBSERVER_FIFO = 1 << 20  # samples an observer may have queued (a bounded channel would stall the sender)
HOST = socket.gethostname()


class ServiceFailed(RuntimeError):
    pass


class ServiceAdapter:
    def __init__(self, session: zenoh.Session, core: Core, run_id: str, gate: StepGate,
                 idle_timeout_s: float = 120.0, faults: Faults | None = None, owners: dict[str, str] | None = None,
                 group: Colocated | None = None, scenario_digest: str = ""):
        self.session = session
        self.scenario_digest = scenario_digest
        self.core = core
        self.run_id = run_id
        self.gate = gate
        self.idle_timeout_s = idle_timeout_s
        self.last_tick: ClockTick | None = None
        self.stop_steps: int | None = None  # the steps the run completed, once the runner said stop
        self.stop_reason = ""  # and why (messages.END_OF_RUN, or who failed)
        self.stopped = False
        self.admission = Admission(core.instance, run_id, owners)
        self.resends = 0
        self._held = HeldMessages()
        self._initial_sent = False
        self._key_info: dict[str, tuple[str, bool]] = {}
        self._data_patterns = core.subscriptions()
        self._group = group
        self._lock = group.lock if group else threading.Lock()
        # the main thread should look: stopped, failed, a held message is due
        self._wake = group.wake if group else threading.Event()
        self._failure: BaseException | None = None
        self._closed = False
        self._terminated = False  # SIGTERM seen: end at the next safe point (never mid-write)
        self._last_rx = time.monotonic()
        self.inline = not core.observer
        faults = faults or Faults()

        self._pubs = {k: faults.wrap_publisher(publisher(session, k)) for k in core.publications()}
        self._done_key = topics.done(run_id, core.instance)
        self._done_pub = publisher(session, self._done_key)
        self._telemetry_key = topics.telemetry(run_id, core.instance)
        self._telemetry_pub = publisher(session, self._telemetry_key)
        self.telemetry = StepTelemetry(core.instance, HOST, core.step_s, gate.links)
        self._eligible_ns: int | None = None  # lockstep: when the clock let the next step run
        self._in_step: tuple[int, float] | None = None  # (k, monotonic start) while core.step(k) runs: pings say it
        self._status_key = topics.status(run_id, core.instance)
        self._status_pub = publisher(session, self._status_key)
        self._sent: dict[int, list[tuple[Any, bytes]]] = {}  # step -> (publisher, payload) (-1: initial outputs)
        # subscribers last but one: in a barrier member their callbacks step the core at once
        # a co-located service's keys come in memory, the runner's through the group (Colocated)
        local = group.local_keys | group.relayed_keys if group else frozenset()
        patterns = [p for p in self._data_patterns if p not in local]
        for extra in (topics.tick(run_id), topics.control(run_id)):
            if group is None and not any(topics.matches(p, extra) for p in patterns):
                patterns.append(extra)
        self._subscribers: list[Any] = []
        if group is not None:  # heard once for the process (kinds.check_group: no observer in a group)
            group.subscribe(self, patterns)
        elif self.inline:
            on_sample = self._on_sample
            self._subscribers = [session.declare_subscriber(
                p, lambda s: on_sample(str(s.key_expr), s.payload.to_bytes())) for p in patterns]
        else:
            self._subscribers = [session.declare_subscriber(p, zenoh.handlers.FifoChannel(OBSERVER_FIFO))
                                 for p in patterns]
        self._runner_watch = session.liveliness().declare_subscriber(
            topics.alive(run_id, "runner"), lambda s: self._on_runner(s.kind))
        # answered on a Zenoh thread without the core's lock: a process that runs answers, a frozen one cannot
        self._ping = session.declare_queryable(topics.ping(run_id, core.instance), self._answer_ping)
        if group is not None:
            group.join(self)
        # declared last: the runner counts this service as up only once it can hear and speak
        self._token = session.liveliness().declare_token(topics.alive(run_id, core.instance))

    @property
    def lock(self) -> threading.Lock:
        return self._lock

    @property
    def wake(self) -> threading.Event:
        return self._wake

    # --- publishing --------------------------------------------------------------------------------
    def _publish(self, outputs: Outputs, step: int) -> None:
        """Put each output; its header's send time is stamped here, just before it is encoded and put, so
        the transport measured at the receiver is the bus's, not the rest of the step's compute."""
        cache = self._sent.setdefault(step, [])
        for key, msg in outputs:
            pub = self._pubs.get(key)
            if pub is None:
                raise ServiceFailed(f"{self.core.instance} published on undeclared key {key}")
            msg.header.sent_ns = time.time_ns()
            payload = encode(msg)
            pub.put(payload)
            cache.append((pub, payload))
            if self._group is not None:
                self._group.route(key, msg, payload)

    def _done(self, k: int, compute_ns: int) -> None:
        tick = self.last_tick
        if self._group is not None and tick is not None and tick.mode == "realtime":
            self._group.done_later(self, k, compute_ns)
        else:
            self.send_done(k, compute_ns)

    def send_done(self, k: int, compute_ns: int, also: list[str] | None = None) -> None:
        h = self.core.header(self._done_key, k)
        payload = encode(StepDone(header=h, service=self.core.instance, compute_ns=compute_ns, also=also or []))
        self._done_pub.put(payload)
        self._sent.setdefault(k, []).append((self._done_pub, payload))

    def _telemetry(self, k: int) -> None:
        """Publish what the telemetry gathered since the last time (kept for a barrier resend like every
        output: a first one sent before its route existed is recovered)."""
        payload = encode(self.telemetry.take(self.core.header(self._telemetry_key, k)))
        self._telemetry_pub.put(payload)
        self._sent.setdefault(k, []).append((self._telemetry_pub, payload))

    def _resend(self, k: int) -> None:
        """Answer a stalled barrier: publish again what this service produced from step k-1 on."""
        for step in sorted(s for s in self._sent if s == -1 or s >= k - 1):
            for pub, payload in self._sent[step]:
                pub.put(payload)
        self.resends += 1

    def report(self) -> CoreReport:
        """The core's report with what the transport counted."""
        links = self.gate.links.samples() if self.gate.links is not None else {}
        a = self.admission
        return self.core.report().model_copy(update={"dropped_messages": a.dropped, "resends": self.resends,
                                                      "links": links, "refused": dict(a.refused)})

    def status(self, state: ServiceState, detail: str = "") -> None:
        h = self.core.header(self._status_key, self.core.steps)
        msg = ServiceStatus(header=h, service=self.core.instance, pid=os.getpid(), state=state,
                            detail=detail, report=self.report(), scheduling=priority.describe(),
                            scenario=self.scenario_digest)
        self._status_pub.put(encode(msg))

    # --- receiving ---------------------------------------------------------------------------------
    def _on_runner(self, kind: zenoh.SampleKind) -> None:
        if kind == zenoh.SampleKind.DELETE:
            with self._lock:
                self._failure = self._failure or ServiceFailed("the runner went away")
                self._wake.set()

    def _on_sample(self, key: str, payload: bytes) -> None:
        """A sample, on a Zenoh thread: handle it and run every step that may run now. Its arrival is
        stamped first, before the lock and the decoding (the transport ends where Zenoh hands it over)."""
        arrived_ns = time.time_ns()
        with self._lock:
            if self._closed or self._failure is not None:
                return
            self._last_rx = time.monotonic()
            try:
                self._handle(key, payload, arrived_ns)
                self._advance()
            except BaseException as exc:
                self._failure = exc
                self._wake.set()

    def deliver(self, key: str, msg: Message, payload: bytes, arrived_ns: int | None = None) -> None:
        """Through the process's group (Colocated; lock held): a co-located service's message or the
        runner's, in memory, as if it had just arrived; or one from another process, decoded once for
        the group, that arrived at `arrived_ns`."""
        if self._closed or self._failure is not None:
            return
        self._last_rx = time.monotonic()
        try:
            self._admit(key, msg, payload, time.time_ns() if arrived_ns is None else arrived_ns,
                        observed=self._classify(key)[1])
            self._advance()
        except BaseException as exc:
            self._failure = exc
            self._wake.set()

    def malformed(self, key: str, detail: str) -> None:
        """A sample the group could not decode (lock held): refused, counted and logged in this service's name."""
        if not self._closed:
            self.admission.refuse("malformed", key, detail)

    def _advance(self) -> None:
        if self._held:
            now = time.time_ns()
            links = self.gate.links
            for key, msg, transport_ms in self._held.due(now):
                self.gate.latest[key] = msg
                ch = links.channel(key) if links else None
                if ch is not None and links is not None:
                    step = self.last_tick.header.step if self.last_tick is not None else msg.header.step
                    links.delivered(ch, key, msg.header.step, step, round((now - msg.header.sent_ns) / 1e6, 4),
                                    transport_ms)
        if not self.stopped:
            self._try_step()
        if self._group is not None:
            self._group.flush()
        if self.stopped or self._held:
            self._wake.set()

    def terminate(self) -> None:
        """From a signal handler: end at the next safe point of the main loop. Only a flag: the handler
        runs on the main thread, maybe inside Event.wait, whose lock it must not take (a deadlock that
        once left services behind their dead runner); the main loop looks at least every 0.5 s."""
        self._terminated = True

    def _drain_fifos(self, limit: int = 10_000) -> int:
        """Observer: handle what the FIFO channels hold, at most `limit` (lock held by the caller),
        stepping after each sample as if it had just arrived (realtime: tick k sees what came before it)."""
        n = 0
        for sub in self._subscribers:
            while n < limit and not self._terminated and (sample := sub.try_recv()) is not None:
                n += 1
                self._handle(str(sample.key_expr), sample.payload.to_bytes(), time.time_ns())
                self._advance()
        if n:
            self._last_rx = time.monotonic()
        return n

    def _classify(self, key: str) -> tuple[str, bool]:
        """(topic, whether the core observes this key), worked out once per key."""
        info = self._key_info.get(key)
        if info is None:
            observed = any(topics.matches(p, key) for p in self._data_patterns)
            info = self._key_info[key] = (topics.topic_of(key), observed)
        return info

    def _handle(self, key: str, payload: bytes, arrived_ns: int) -> None:
        topic, observed = self._classify(key)
        try:
            msg = decode(topic, payload)
        except MalformedMessage as exc:
            self.admission.refuse("malformed", key, str(exc))
            return
        self._admit(key, msg, payload, arrived_ns, observed)

    def _admit(self, key: str, msg: Message, payload: bytes, arrived_ns: int, observed: bool) -> None:
        fresh = self.admission.admit(key, msg, self.last_tick)
        if fresh is None:
            return
        if observed and fresh:  # a barrier resend's duplicates are not recorded twice
            self.core.observe(key, msg, payload)
        if isinstance(msg, ClockTick):
            self._on_tick(msg)
        elif isinstance(msg, RunControl):
            if msg.scope == "all" or self.core.observer:  # a barrier member outlasts the observers' stop
                self.stopped = True
                self.stop_steps = msg.completed_steps
                self.stop_reason = msg.reason
        elif (self.gate.links is not None and self.last_tick is not None and self.last_tick.mode == "realtime"
              and (ch := self.gate.links.channel(key)) is not None):
            self._held.hold(key, msg, ch, arrived_ns)
        else:
            self.gate.put(key, msg)

    def _on_tick(self, msg: ClockTick) -> None:
        last = self.last_tick
        if last is None or (msg.horizon, msg.header.step) >= (last.horizon, last.header.step):
            if last is None or msg.header.step > last.header.step:
                for old in [s for s in self._sent if 0 <= s < msg.header.step - 1]:  # kept for _resend
                    del self._sent[old]
            self.last_tick = msg
        if msg.resend:
            self.admission.resend_seen()
            self._resend(msg.header.step)

    def _try_step(self) -> None:
        """Run every step the gate lets run now (services.runtime.gate): lockstep up to the horizon as
        inputs come in, trailing the clock's confirmation by up to 2 report_every - 1 steps; realtime on
        each tick with the latest inputs."""
        tick = self.last_tick
        if tick is None:
            return
        if not self._initial_sent:
            self._publish(self.core.initial_outputs(), -1)
            self._initial_sent = True
        gate = self.gate
        while True:
            k = gate.next_step
            if tick.mode == "lockstep":
                if k > tick.final_step or k > tick.horizon:
                    return
                if self._eligible_ns is None:  # the clock lets k run and k - 1 is done: from here it waits
                    self._eligible_ns = time.perf_counter_ns()
                inputs = gate.lockstep_inputs(k)
                if inputs is None:
                    return
                t0 = time.perf_counter_ns()
                wait_ns = t0 - self._eligible_ns
            else:
                if k > tick.header.step:
                    return
                k = tick.header.step  # skip ticks we were too slow for
                inputs = gate.realtime_inputs(k)
                t0 = time.perf_counter_ns()
                wait_ns = max(0, time.time_ns() - tick.header.sent_ns)  # the tick's transport and our queue
            self._eligible_ns = None
            self._in_step = (k, time.monotonic())
            outputs = self.core.step(k, inputs)
            self._in_step = None
            compute_ns = time.perf_counter_ns() - t0
            self._publish(outputs, k)
            self.telemetry.stepped(k, compute_ns, wait_ns)
            report = tick.is_report_step(k, tick.report_every, tick.final_step)
            if k == 0 or (not self.core.observer and report):
                self._done(k, compute_ns)  # observers too at 0: proves every route to them
            if report and self.telemetry.due(tick.mode == "realtime", k, tick.final_step):
                self._telemetry(k)
            gate.stepped(k)

    def poll(self) -> float | None:
        """One pass of the process's main loop (lock held): work off the observer's queue and the held
        messages that are due; raise what failed on a Zenoh thread; None once the runner said stop
        (or went away), else how long the main thread may wait for the next pass."""
        if not self.inline:
            self._drain_fifos()
            self._advance()
        elif self._held:
            self._advance()
        if self._terminated:
            raise SystemExit(143)
        if self._failure is not None:
            raise self._failure
        if self.stopped:
            return None
        if not self._held and time.monotonic() - self._last_rx >= self.idle_timeout_s:
            raise ServiceFailed(f"{self.core.instance}: nothing received for {self.idle_timeout_s} s")
        wait = OBSERVER_POLL_S if not self.inline else 0.5
        release = self._held.next_release_ns()
        if release is not None:
            wait = max(0.0, min(wait, (release - time.time_ns()) / 1e9))
        return wait

    def drain_after_stop(self, stall_s: float = 10.0) -> None:
        """An observer may get the stop before the last messages of other links, or be behind (a slow
        disk, many vessels): it works on through its queue to the last completed step, as long as it
        makes progress; the runner waits for it (and names it if it stalls)."""
        if self.inline or self.stop_steps is None:
            return
        last_progress, done = time.monotonic(), self.core.steps
        heartbeat = time.monotonic()
        while time.monotonic() - last_progress < stall_s and not self._terminated:
            with self._lock:
                self.stopped = False
                self._drain_fifos()
                self._try_step()
                self.stopped = True
                if self.core.steps >= self.stop_steps:
                    return
                if self.core.steps > done:
                    last_progress, done = time.monotonic(), self.core.steps
                if time.monotonic() - heartbeat >= 1.0:  # the runner waits while it hears we are working on
                    self.status("running", f"{self.core.steps} of {self.stop_steps} steps")
                    heartbeat = time.monotonic()
            time.sleep(OBSERVER_POLL_S)

    def quiesce(self) -> None:
        """From here on a late sample on a Zenoh thread does nothing (call before core.finish())."""
        with self._lock:
            self._closed = True

    def close(self, state: ServiceState, detail: str = "") -> None:
        self.quiesce()
        try:
            self.status(state, detail)
        finally:
            self._token.undeclare()
            for s in self._subscribers:
                s.undeclare()
            self._runner_watch.undeclare()
            self._ping.undeclare()

    def _answer_ping(self, query: zenoh.Query) -> None:
        """On a Zenoh thread, without the core's lock (a process that runs answers, a frozen one cannot):
        this host's name and its clock, for the runner's clock-offset probe (services.runtime.probe),
        and, while the core is inside a step, which one and for how long, so a stalled barrier names
        the core that does not return rather than those waiting for its outputs (Supervisor.ping)."""
        busy = self._in_step
        answer = PingAnswer(host=HOST, time_ns=time.time_ns(), stepping=None if busy is None else StepInProgress(
            step=busy[0], for_s=round(max(0.0, time.monotonic() - busy[1]), 3)))
        query.reply(query.key_expr, answer.model_dump_json().encode())
