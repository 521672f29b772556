"""The thin Zenoh adapter around a core: decode inputs, call the core, encode outputs.

Lockstep: step k once every message in `core.needs(k)` has arrived (by stamp, whatever the arrival
order) and the clock's horizon allows it, publish the outputs, then `done` on the report steps.
Realtime: on tick k step at once with the latest message per key. A malformed or schema-invalid
message is dropped, counted and logged; the service goes on.

Threads: a barrier member (on the plant/controller loop) handles every sample inside the Zenoh
callback, under one lock, and steps right there: handing it to the main thread cost a second
thread wake-up per message (~80 µs of CPU here). An observer (the recorder) is off that loop: its
samples wait in Zenoh FIFO channels, which it drains every OBSERVER_POLL_S, so no Python runs per
message on Zenoh's threads. The main thread waits for the end, a failure, the idle timeout, and
(realtime) the release times of link-delayed messages.
"""

from __future__ import annotations

import heapq
import logging
import os
import signal
import threading
import time

import zenoh

from contracts import topics
from contracts.messages import (
    ClockTick,
    MalformedMessage,
    Message,
    RunControl,
    ServiceStatus,
    StepDone,
    decode,
    encode,
)
from services.runtime.core import Core
from services.runtime.links import LinkPolicy, history_window
from services.runtime.zenoh_session import publisher

log = logging.getLogger("usvcosim.service")

OBSERVER_POLL_S = 0.005
OBSERVER_FIFO = 1 << 20  # samples an observer may have queued (a bounded channel would stall the sender)


class ServiceFailed(RuntimeError):
    pass


class ServiceAdapter:
    def __init__(self, session: zenoh.Session, core: Core, run_id: str, idle_timeout_s: float = 120.0,
                 links: LinkPolicy | None = None, window: int = 1):
        self.session = session
        self.core = core
        self.run_id = run_id
        self.idle_timeout_s = idle_timeout_s
        self.inbox: dict[tuple[str, int], Message] = {}
        self.latest: dict[str, Message] = {}
        self.last_tick: ClockTick | None = None
        self.stop_steps = 0
        self.links = links
        self.window = window
        self._held: list[tuple[int, int, str, Message]] = []  # realtime link emulation: (release_ns, n, key, msg)
        self._held_n = 0
        self._last_release: dict[str, int] = {}
        self.next_step = 0
        self.stopped = False
        self.state = "ready"
        self.detail = ""
        self._initial_sent = False
        self._key_info: dict[str, tuple[str, bool]] = {}
        self._data_patterns = core.subscriptions()
        self._lock = threading.Lock()
        self._wake = threading.Event()  # the main thread should look: stopped, failed, a held message is due
        self._failure: BaseException | None = None
        self._closed = False
        self._terminated = False  # SIGTERM seen: end at the next safe point (never mid-write)
        self._last_rx = time.monotonic()
        self.inline = core.in_barrier

        self._pubs = {k: publisher(session, k) for k in core.publications()}
        self._done_key = topics.done(run_id, core.instance)
        self._done_pub = publisher(session, self._done_key)
        self._status_key = topics.status(run_id, core.instance)
        self._status_pub = publisher(session, self._status_key)
        self._lost_once = False
        self._lose_initial = os.environ.get("USVCOSIM_LOSE_INITIAL_OUTPUTS") == core.instance
        inject = os.environ.get("USVCOSIM_FAIL_AT_STEP", "")  # "INSTANCE:STEP", see _try_step
        self._fail_at = int(inject.rpartition(":")[2]) if inject.rpartition(":")[0] == core.instance else None
        self._sent: dict[int, list] = {}  # step -> (publisher, payload) sent for it (-1: initial outputs)
        # subscribers last but one: in a barrier member their callbacks step the core at once
        patterns = list(self._data_patterns)
        for extra in (topics.tick(run_id), topics.control(run_id)):
            if not any(topics.matches(p, extra) for p in patterns):
                patterns.append(extra)
        if self.inline:
            on_sample = self._on_sample
            self._subscribers = [session.declare_subscriber(
                p, lambda s: on_sample(str(s.key_expr), s.payload.to_bytes())) for p in patterns]
        else:
            self._subscribers = [session.declare_subscriber(p, zenoh.handlers.FifoChannel(OBSERVER_FIFO))
                                 for p in patterns]
        self._runner_watch = session.liveliness().declare_subscriber(
            topics.alive(run_id, "runner"), lambda s: self._on_sample("__runner__", s.kind))
        # declared last: the runner counts this service as up only once it can hear and speak
        self._token = session.liveliness().declare_token(topics.alive(run_id, core.instance))

    # --- publishing --------------------------------------------------------------------------------
    def _publish(self, outputs: list[tuple[str, Message]], step: int) -> None:
        cache = self._sent.setdefault(step, [])
        # fault injection for tests: lose the first outputs this service publishes on the wire (the
        # barrier's resend must recover them)
        lose = bool(outputs) and not self._lost_once and self._lose_initial
        self._lost_once = self._lost_once or lose
        for key, msg in outputs:
            pub = self._pubs.get(key)
            if pub is None:
                raise ServiceFailed(f"{self.core.instance} published on undeclared key {key}")
            payload = encode(msg)
            if not lose:
                pub.put(payload)
            cache.append((pub, payload))

    def _done(self, k: int, compute_ns: int) -> None:
        h = self.core.header(self._done_key, k)
        payload = encode(StepDone(header=h, service=self.core.instance, compute_ns=compute_ns))
        self._done_pub.put(payload)
        self._sent.setdefault(k, []).append((self._done_pub, payload))

    def _resend(self, k: int) -> None:
        """Answer a stalled barrier: publish again what this service produced from step k-1 on."""
        for step in sorted(s for s in self._sent if s == -1 or s >= k - 1):
            for pub, payload in self._sent[step]:
                pub.put(payload)
        self.core.counters.extra["resends"] = self.core.counters.extra.get("resends", 0) + 1

    def status(self, state: str, detail: str = "") -> None:
        c = self.core.counters
        h = self.core.header(self._status_key, c.steps)
        msg = ServiceStatus(header=h, service=self.core.instance, pid=os.getpid(), state=state,
                            steps=c.steps, errors=c.errors, dropped_messages=c.dropped_messages,
                            detail=detail, stats=c.extra)
        self._status_pub.put(encode(msg))

    # --- receiving ---------------------------------------------------------------------------------
    def _on_sample(self, key: str, payload) -> None:
        """A sample, on a Zenoh thread: handle it and run every step that may run now."""
        with self._lock:
            if self._closed or self._failure is not None:
                return
            self._last_rx = time.monotonic()
            try:
                self._handle(key, payload)
                self._advance()
            except BaseException as exc:  # noqa: BLE001 (the main thread raises it)
                self._failure = exc
                self._wake.set()

    def _advance(self) -> None:
        if self._held:
            self._release_due()
        if not self.stopped:
            self._try_step()
        if self.stopped or self._held:
            self._wake.set()

    def terminate(self) -> None:
        """From a signal handler: end at the next safe point of the main loop (lock-free)."""
        self._terminated = True
        self._wake.set()

    def _drain_fifos(self, limit: int = 10_000) -> int:
        """Observer: handle what the FIFO channels hold, at most `limit` (lock held by the caller),
        stepping after each sample as if it had just arrived (realtime: tick k sees what came before it)."""
        n = 0
        for sub in self._subscribers:
            while n < limit and not self._terminated and (sample := sub.try_recv()) is not None:
                n += 1
                self._handle(str(sample.key_expr), sample.payload.to_bytes())
                self._advance()
        if n:
            self._last_rx = time.monotonic()
        return n

    def _classify(self, key: str) -> tuple[str, bool]:
        info = self._key_info.get(key)
        if info is None:
            try:
                topic = topics.parse(key).topic
            except ValueError:
                topic = ""
            observed = any(topics.matches(p, key) for p in self._data_patterns)
            info = self._key_info[key] = (topic, observed)
        return info

    def _handle(self, key: str, payload) -> None:
        if key == "__runner__":
            if payload == zenoh.SampleKind.DELETE:
                raise ServiceFailed("the runner went away")
            return
        topic, observed = self._classify(key)
        try:
            msg = decode(topic, payload)
        except MalformedMessage as exc:
            self.core.counters.dropped_messages += 1
            log.warning("%s: dropped malformed message on %s: %s", self.core.instance, key, exc)
            return
        if msg.header.run_id != self.run_id:
            self.core.counters.dropped_messages += 1
            log.warning("%s: dropped message of another run on %s", self.core.instance, key)
            return
        if observed:
            self.core.observe(key, msg, payload)
        if (self.links is not None and self.last_tick is not None and self.last_tick.mode == "realtime"
                and not isinstance(msg, (ClockTick, RunControl))):
            ch = self.links.channel(key)
            if ch is not None:
                self._hold(key, msg, ch)
                return
        if isinstance(msg, ClockTick):
            if self.last_tick is None or (msg.horizon, msg.header.step) >= (self.last_tick.horizon,
                                                                            self.last_tick.header.step):
                if self.last_tick is None or msg.header.step > self.last_tick.header.step:
                    for old in [s for s in self._sent if 0 <= s < msg.header.step - 1]:  # kept for _resend
                        del self._sent[old]
                self.last_tick = msg
            if msg.resend:
                self._resend(msg.header.step)
        elif isinstance(msg, RunControl):
            self.stopped = True
            self.detail = msg.reason
            self.stop_steps = msg.completed_steps
        else:
            self.inbox[(key, msg.header.step)] = msg
            self.latest[key] = msg

    def _hold(self, key: str, msg: Message, ch) -> None:
        """Realtime link emulation: keep a message until its emulated delay has passed (or drop it)."""
        now = time.time_ns()
        ch.stats.transport_ms.append(round((now - msg.header.sent_ns) / 1e6, 4))
        delay = ch.realtime(msg.header.step)
        if delay is None:
            return
        release = now + int(delay * 1e9)
        if not ch.reorder:
            release = max(release, self._last_release.get(key, 0))
            self._last_release[key] = release
        self._held_n += 1
        heapq.heappush(self._held, (release, self._held_n, key, msg))

    def _release_due(self) -> None:
        now = time.time_ns()
        while self._held and self._held[0][0] <= now:
            _, _, key, msg = heapq.heappop(self._held)
            self.latest[key] = msg
            ch = self.links.channel(key) if self.links else None
            if ch is not None:
                ch.stats.latencies_ms.append(round((now - msg.header.sent_ns) / 1e6, 4))

    def _try_step(self) -> None:
        """Run every step that may run now.

        Lockstep: step k runs once its inputs (by stamp) are all here and k <= the tick's horizon: the
        plant -> controller -> plant loop takes two hops per step while the clock confirms only every
        `report_every`-th step N (a `done` then), trailing up to 2N - 1 steps behind. The computed values
        are the same stamped inputs whatever the horizon. Realtime: step k runs on tick k with the
        latest message per key, and every step is confirmed.
        """
        if self.last_tick is None:
            return
        if not self._initial_sent:
            self._publish(self.core.initial_outputs(), -1)
            self._initial_sent = True
        while True:
            k = self.next_step
            tick = self.last_tick
            if tick.mode == "lockstep":
                if k > tick.final_step or k > tick.horizon:
                    return
                needs = self.core.needs(k)
                if self.links is not None:
                    resolved = [(n.key, n.stamp, self.links.stamp(n.key, n.stamp)) for n in needs]
                else:
                    resolved = [(n.key, n.stamp, n.stamp) for n in needs]
                if any((key, used) not in self.inbox for key, _, used in resolved):
                    return
                inputs = {key: self.inbox[(key, used)] for key, _, used in resolved}
                if self.links is not None:
                    for key, wanted, used in resolved:
                        self.links.record(key, wanted, used)
            else:
                if k > self.last_tick.header.step:
                    return
                k = self.next_step = self.last_tick.header.step  # skip ticks we were too slow for
                inputs = {n.key: self.latest.get(n.key) for n in self.core.needs(k)}
            if self._fail_at == k:  # fault injection for tests: a core that raises mid-run
                raise RuntimeError(f"injected fault at step {k}")
            t0 = time.perf_counter_ns()
            outputs = self.core.step(k, inputs)
            self._publish(outputs, k)
            if k == 0 or (self.core.in_barrier and tick.is_report_step(k, tick.report_every, tick.final_step)):
                self._done(k, time.perf_counter_ns() - t0)  # observers too at 0: proves every route to them
            self.next_step = k + 1
            for ks in [ks for ks in self.inbox if 0 < ks[1] < k - self.window]:
                del self.inbox[ks]

    def run(self) -> None:
        """Serve until the runner says stop (or goes away); raise what failed on a Zenoh thread."""
        with self._lock:
            self.status("ready")
            self.state = "running"
        while True:
            with self._lock:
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
                    break
                if not self._held and time.monotonic() - self._last_rx >= self.idle_timeout_s:
                    raise ServiceFailed(f"{self.core.instance}: nothing received for {self.idle_timeout_s} s")
                wait = OBSERVER_POLL_S if not self.inline else 0.5
                if self._held:
                    wait = max(0.0, min(wait, (self._held[0][0] - time.time_ns()) / 1e9))
                self._wake.clear()
            if not self.inline:
                time.sleep(wait)
            else:
                self._wake.wait(wait)
        self._drain_after_stop()

    def _drain_after_stop(self, timeout_s: float = 5.0) -> None:
        """An observer may get the stop before the last messages of other links: finish those steps."""
        if self.inline:
            return
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not self._terminated:
            with self._lock:
                self.stopped = False
                self._drain_fifos()
                self._try_step()
                self.stopped = True
                if self.core.counters.steps >= self.stop_steps:
                    return
            time.sleep(OBSERVER_POLL_S)

    def quiesce(self) -> None:
        """From here on a late sample on a Zenoh thread does nothing (call before core.finish())."""
        with self._lock:
            self._closed = True

    def close(self, state: str, detail: str = "") -> None:
        self.quiesce()
        if self.links is not None:
            self.core.counters.extra["links"] = self.links.stats()
        try:
            self.status(state, detail)
        finally:
            self._token.undeclare()
            for s in self._subscribers:
                s.undeclare()
            self._runner_watch.undeclare()


def _die_with_parent() -> None:
    """A service the runner started ends (SIGTERM: files closed cleanly) when the runner dies, even
    by SIGKILL, when the Zenoh liveliness of a router that died with it may never be retracted."""
    parent = os.environ.get("USVCOSIM_PARENT_PID")
    if not parent:
        return
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG (Linux)
    except (OSError, AttributeError):
        pass
    if os.getppid() != int(parent):  # the runner died before we got here
        raise SystemExit(143)


def serve(instance: str, connect: str, run_id: str, build, scenario=None) -> int:
    """Open a peer session, build the core with `build()`, serve; the exit code says how it ended."""
    from services.runtime.zenoh_session import peer_config

    serving: list[ServiceAdapter] = []

    def _term(signum, frame):  # noqa: ARG001
        if serving:  # never raise into the middle of a step or an MCAP record
            serving[0].terminate()
        else:
            raise SystemExit(143)

    signal.signal(signal.SIGTERM, _term)
    _die_with_parent()
    logging.basicConfig(level=logging.INFO, format=f"%(asctime)s {instance} %(levelname)s %(message)s")
    core = build()
    code = 0
    with zenoh.open(peer_config(connect)) as session:
        links = LinkPolicy(scenario, instance) if scenario is not None and scenario.links else None
        window = history_window(scenario) if scenario is not None else 1
        adapter = ServiceAdapter(session, core, run_id, links=links, window=window)
        serving.append(adapter)
        state, detail = "stopped", ""
        try:
            adapter.run()
        except BaseException as exc:  # report, then exit non-zero: the runner names us
            state, detail = "failed", f"{type(exc).__name__}: {exc}"
            code = exc.code if isinstance(exc, SystemExit) and isinstance(exc.code, int) else 1
            log.error("%s failed: %s", instance, detail)
        finally:
            adapter.quiesce()
            try:
                core.finish()
            except Exception as exc:  # noqa: BLE001 (still close the session)
                state, detail, code = "failed", f"finish: {exc}", 1
            adapter.close(state, detail)
    return code
