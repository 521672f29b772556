"""The Zenoh adapter around a core: transport only. Samples in -> decode -> the service protocol
(services.runtime.protocol: what it takes, when the core steps, what it publishes, done, resends) ->
bytes out on the Zenoh publishers; its liveliness token, the runner's watch and the ping queryable.
A malformed message is dropped, counted and logged; the service goes on.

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
import threading
import time
from typing import Any

import zenoh

from usvcosim.contracts import topics
from usvcosim.contracts.messages import (
    CoreReport,
    MalformedMessage,
    Message,
    PingAnswer,
    ServiceState,
    StepInProgress,
)
from usvcosim.services.core import Core
from usvcosim.services.kinds import decode
from usvcosim.services.runtime.colocated import Colocated
from usvcosim.services.runtime.faults import Faults
from usvcosim.services.runtime.gate import StepGate
from usvcosim.services.runtime.protocol import HOST, ServiceFailed, ServiceProtocol
from usvcosim.services.runtime.session import publisher

log = logging.getLogger("usvcosim.service")

OBSERVER_POLL_S = 0.005
OBSERVER_FIFO = 1 << 20  # samples an observer may have queued (a bounded channel would stall the sender)


class ServiceAdapter:
    def __init__(self, session: zenoh.Session, core: Core, run_id: str, gate: StepGate,
                 idle_timeout_s: float = 120.0, faults: Faults | None = None, owners: dict[str, str] | None = None,
                 group: Colocated | None = None, scenario_digest: str = ""):
        self.session = session
        self.core = core
        self.run_id = run_id
        self.gate = gate
        self.idle_timeout_s = idle_timeout_s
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
        self.protocol = ServiceProtocol(
            core, run_id, gate, self._put, route=group.route if group else None,
            done_later=(lambda k, compute_ns: group.done_later(self, k, compute_ns)) if group else None,
            owners=owners, scenario_digest=scenario_digest)
        self._pubs = {k: faults.wrap_publisher(publisher(session, k)) for k in core.publications()}
        self._pubs.update({k: publisher(session, k) for k in self.protocol.keys if k not in self._pubs})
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

    @property
    def stop_steps(self) -> int | None:
        return self.protocol.stop_steps

    @property
    def stop_reason(self) -> str:
        return self.protocol.stop_reason

    def _put(self, key: str, payload: bytes) -> None:
        self._pubs[key].put(payload)

    def send_done(self, k: int, compute_ns: int, also: list[str] | None = None) -> None:
        """(Colocated, realtime) one `done` for this and the other services of the process that finished k."""
        self.protocol.send_done(k, compute_ns, also)

    def report(self) -> CoreReport:
        return self.protocol.report()

    def status(self, state: ServiceState, detail: str = "") -> None:
        self._put(self.protocol.status_key, self.protocol.status(state, detail))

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
            self.protocol.admit(key, msg, payload, time.time_ns() if arrived_ns is None else arrived_ns,
                                observed=self._classify(key)[1])
            self._advance()
        except BaseException as exc:
            self._failure = exc
            self._wake.set()

    def malformed(self, key: str, detail: str) -> None:
        """A sample the group could not decode (lock held): refused, counted and logged in this service's name."""
        if not self._closed:
            self.protocol.admission.refuse("malformed", key, detail)

    def _advance(self) -> None:
        self.protocol.advance()
        if self._group is not None:
            self._group.flush()
        if self.protocol.stopped or self.protocol.held:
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
            self.protocol.admission.refuse("malformed", key, str(exc))
            return
        self.protocol.admit(key, msg, payload, arrived_ns, observed)

    def poll(self) -> float | None:
        """One pass of the process's main loop (lock held): work off the observer's queue and the held
        messages that are due; raise what failed on a Zenoh thread; None once the runner said stop
        (or went away), else how long the main thread may wait for the next pass."""
        held = self.protocol.held
        if not self.inline:
            self._drain_fifos()
            self._advance()
        elif held:
            self._advance()
        if self._terminated:
            raise SystemExit(143)
        if self._failure is not None:
            raise self._failure
        if self.protocol.stopped:
            return None
        if not held and time.monotonic() - self._last_rx >= self.idle_timeout_s:
            raise ServiceFailed(f"{self.core.instance}: nothing received for {self.idle_timeout_s} s")
        wait = OBSERVER_POLL_S if not self.inline else 0.5
        release = held.next_release_ns()
        if release is not None:
            wait = max(0.0, min(wait, (release - time.time_ns()) / 1e9))
        return wait

    def drain_after_stop(self, stall_s: float = 10.0) -> None:
        """An observer may get the stop before the last messages of other links, or be behind (a slow
        disk, many vessels): it works on through its queue to the last completed step, as long as it
        makes progress; the runner waits for it (and names it if it stalls)."""
        p = self.protocol
        if self.inline or p.stop_steps is None:
            return
        last_progress, done = time.monotonic(), self.core.steps
        heartbeat = time.monotonic()
        while time.monotonic() - last_progress < stall_s and not self._terminated:
            with self._lock:
                p.stopped = False
                self._drain_fifos()
                p.try_step()
                p.stopped = True
                if self.core.steps >= p.stop_steps:
                    return
                if self.core.steps > done:
                    last_progress, done = time.monotonic(), self.core.steps
                if time.monotonic() - heartbeat >= 1.0:  # the runner waits while it hears we are working on
                    self.status("running", f"{self.core.steps} of {p.stop_steps} steps")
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
        busy = self.protocol.in_step
        answer = PingAnswer(host=HOST, time_ns=time.time_ns(), stepping=None if busy is None else StepInProgress(
            step=busy[0], for_s=round(max(0.0, time.monotonic() - busy[1]), 3)))
        query.reply(query.key_expr, answer.model_dump_json().encode())
