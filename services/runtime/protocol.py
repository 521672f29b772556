"""The service protocol around one core, without a transport (libcosim's slave: what a participant does,
apart from how its bytes move): which received messages it takes, ticks and the step driver (lockstep up
to the clock's horizon as inputs come in; realtime on each tick with the latest inputs), the initial
outputs, `done` and telemetry on their cadence, the barrier's resends, the stop, and what it reports.

Its transport is three callables: `put(key, payload)` puts bytes on the bus, `route(key, message, payload)`
hands a published message to the services of the same process in memory, `done_later(k, compute_ns)`
(realtime, services sharing a process) collects one `done` for all of them. The Zenoh adapter
(services.runtime.adapter) decodes what arrives and feeds `admit` and `advance`; a test drives the same
object with plain lists (tests/unit/test_protocol.py).
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Callable

from usvcosim.contracts import topics
from usvcosim.contracts.messages import (
    ClockTick,
    CoreReport,
    Message,
    RunControl,
    ServiceState,
    ServiceStatus,
    StepDone,
    encode,
)
from usvcosim.services.core import Core, Outputs
from usvcosim.services.runtime import priority
from usvcosim.services.runtime.admission import Admission
from usvcosim.services.runtime.gate import StepGate
from usvcosim.services.runtime.links import HeldMessages
from usvcosim.services.runtime.telemetry import StepTelemetry

HOST = socket.gethostname()

Put = Callable[[str, bytes], None]
Route = Callable[[str, Message, bytes], None]


class ServiceFailed(RuntimeError):
    pass


class ServiceProtocol:
    """One service's side of the run's protocol (docs/ARCHITECTURE.md, "Step semantics")."""

    def __init__(self, core: Core, run_id: str, gate: StepGate, put: Put, route: Route | None = None,
                 done_later: Callable[[int, int], None] | None = None, owners: dict[str, str] | None = None,
                 scenario_digest: str = ""):
        self.core = core
        self.run_id = run_id
        self.gate = gate
        self.scenario_digest = scenario_digest
        self._put = put
        self._route = route
        self._done_later = done_later
        self.admission = Admission(core.instance, run_id, owners)
        self.last_tick: ClockTick | None = None
        self.stop_steps: int | None = None  # the steps the run completed, once the runner said stop
        self.stop_reason = ""  # and why (messages.END_OF_RUN, or who failed)
        self.stopped = False
        self.resends = 0
        self.held = HeldMessages()
        self.links_closed = False  # realtime, after the last step: nothing more goes through the links
        self.in_step: tuple[int, float] | None = None  # (k, monotonic start) while core.step(k) runs: pings say it
        self.telemetry = StepTelemetry(core.instance, HOST, core.step_s, gate.links)
        self._published = frozenset(core.publications())
        self._initial_sent = False
        self._eligible_ns: int | None = None  # lockstep: when the clock let the next step run
        self._sent: dict[int, list[tuple[str, bytes]]] = {}  # step -> (key, payload) (-1: initial outputs)
        self._done_key = topics.done(run_id, core.instance)
        self._telemetry_key = topics.telemetry(run_id, core.instance)
        self.status_key = topics.status(run_id, core.instance)

    @property
    def keys(self) -> list[str]:
        """Every key it puts on: the core's, its done, telemetry and status."""
        return [*self.core.publications(), self._done_key, self._telemetry_key, self.status_key]

    # --- publishing --------------------------------------------------------------------------------
    def _publish(self, outputs: Outputs, step: int) -> None:
        """Put each output; its header's send time is stamped here, just before it is encoded and put, so
        the transport measured at the receiver is the bus's, not the rest of the step's compute."""
        cache = self._sent.setdefault(step, [])
        for key, msg in outputs:
            if key not in self._published:
                raise ServiceFailed(f"{self.core.instance} published on undeclared key {key}")
            msg.header.sent_ns = time.time_ns()
            payload = encode(msg)
            self._put(key, payload)
            cache.append((key, payload))
            if self._route is not None:
                self._route(key, msg, payload)

    def _done(self, k: int, compute_ns: int) -> None:
        tick = self.last_tick
        if self._done_later is not None and tick is not None and tick.mode == "realtime":
            self._done_later(k, compute_ns)
        else:
            self.send_done(k, compute_ns)

    def send_done(self, k: int, compute_ns: int, also: list[str] | None = None) -> None:
        h = self.core.header(self._done_key, k)
        payload = encode(StepDone(header=h, service=self.core.instance, compute_ns=compute_ns, also=also or []))
        self._put(self._done_key, payload)
        self._sent.setdefault(k, []).append((self._done_key, payload))

    def _telemetry(self, k: int) -> None:
        """Publish what the telemetry gathered since the last time (kept for a barrier resend like every
        output: a first one sent before its route existed is recovered)."""
        payload = encode(self.telemetry.take(self.core.header(self._telemetry_key, k)))
        self._put(self._telemetry_key, payload)
        self._sent.setdefault(k, []).append((self._telemetry_key, payload))

    def _resend(self, k: int) -> None:
        """Answer a stalled barrier: publish again what this service produced from step k-1 on."""
        for step in sorted(s for s in self._sent if s == -1 or s >= k - 1):
            for key, payload in self._sent[step]:
                self._put(key, payload)
        self.resends += 1

    def report(self) -> CoreReport:
        """The core's report with what the protocol counted."""
        links = self.gate.links.samples() if self.gate.links is not None else {}
        a = self.admission
        return self.core.report().model_copy(update={"dropped_messages": a.dropped, "resends": self.resends,
                                                      "links": links, "refused": dict(a.refused)})

    def status(self, state: ServiceState, detail: str = "") -> bytes:
        """Its ServiceStatus, encoded: how it is (ready, running, stopped, failed), with its report."""
        h = self.core.header(self.status_key, self.core.steps)
        return encode(ServiceStatus(header=h, service=self.core.instance, pid=os.getpid(), state=state,
                                    detail=detail, report=self.report(), scheduling=priority.describe(),
                                    scenario=self.scenario_digest))

    # --- receiving ---------------------------------------------------------------------------------
    def admit(self, key: str, msg: Message, payload: bytes | None, arrived_ns: int, observed: bool) -> None:
        """A decoded message on `key` (observed: it matches the core's subscriptions): refused and counted
        (another run, not from the key's owner, a replay), or taken: a tick, a stop, a link-delayed message
        held until its release (realtime), or an input for the gate."""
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
              and not self.links_closed and (ch := self.gate.links.channel(key)) is not None):
            self.held.hold(key, msg, ch, arrived_ns)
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

    def _close_links(self) -> None:
        """Realtime, after the last step: what is still inside its emulated delay is delivered to no step."""
        links = self.gate.links
        for key, transport_ms in self.held.held():
            if links is not None and (ch := links.channel(key)) is not None:
                ch.stats.in_flight_at_end(transport_ms)
        self.links_closed, self.held = True, HeldMessages()

    def release_held(self) -> None:
        """Realtime: the link-delayed messages whose release time has come go to the gate."""
        if not self.held:
            return
        now = time.time_ns()
        links = self.gate.links
        for key, msg, transport_ms in self.held.due(now):
            self.gate.latest[key] = msg
            ch = links.channel(key) if links else None
            if ch is not None and links is not None:
                step = self.last_tick.header.step if self.last_tick is not None else msg.header.step
                links.delivered(ch, key, msg.header.step, step, round((now - msg.header.sent_ns) / 1e6, 4),
                                transport_ms)

    def advance(self) -> None:
        """What follows a message: release what is due, then run every step that may run now."""
        self.release_held()
        if not self.stopped:
            self.try_step()

    def try_step(self) -> None:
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
            self.in_step = (k, time.monotonic())
            outputs = self.core.step(k, inputs)
            self.in_step = None
            compute_ns = time.perf_counter_ns() - t0
            self._publish(outputs, k)
            self.telemetry.stepped(k, compute_ns, wait_ns)
            report = tick.is_report_step(k, tick.report_every, tick.final_step)
            telemetry = report and self.telemetry.due(tick.mode == "realtime", k, tick.final_step)
            last = tick.mode == "realtime" and k == tick.final_step
            if telemetry and last:
                # realtime's last telemetry goes ahead of its done (a runner that has every last done has
                # every telemetry on its way before it: over a congested link, seconds behind), and the links
                # close: what arrives after the last step is delivered to no step, so it is not logged
                self._telemetry(k)
                self._close_links()
            if k == 0 or (not self.core.observer and report):
                self._done(k, compute_ns)  # observers too at 0: proves every route to them
            if telemetry and not last:
                self._telemetry(k)
            gate.stepped(k)
