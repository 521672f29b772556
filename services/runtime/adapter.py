"""The thin Zenoh adapter around a core: decode inputs, call the core, encode outputs.

Lockstep: on tick k, wait until every message in `core.needs(k)` has arrived (by stamp, whatever
the arrival order), step, publish the outputs, then `done`. Realtime: on tick k step at once with
the latest message per key. A malformed or schema-invalid message is dropped, counted and logged;
the service goes on.
"""

from __future__ import annotations

import heapq
import logging
import os
import queue
import signal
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


class ServiceFailed(RuntimeError):
    pass


class ServiceAdapter:
    def __init__(self, session: zenoh.Session, core: Core, run_id: str, idle_timeout_s: float = 120.0,
                 links: LinkPolicy | None = None, window: int = 1):
        self.session = session
        self.core = core
        self.run_id = run_id
        self.idle_timeout_s = idle_timeout_s
        self.q: queue.SimpleQueue = queue.SimpleQueue()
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
        push = self.q.put

        def on_sample(sample: zenoh.Sample) -> None:
            push((str(sample.key_expr), sample.payload.to_bytes()))

        patterns = list(self._data_patterns)
        for extra in (topics.tick(run_id), topics.control(run_id)):
            if not any(topics.matches(p, extra) for p in patterns):
                patterns.append(extra)
        self._subscribers = [session.declare_subscriber(p, on_sample) for p in patterns]
        self._runner_watch = session.liveliness().declare_subscriber(
            topics.alive(run_id, "runner"), lambda s: push(("__runner__", s.kind)))
        self._pubs = {k: publisher(session, k) for k in core.publications()}
        self._done_key = topics.done(run_id, core.instance)
        self._done_pub = publisher(session, self._done_key)
        self._status_key = topics.status(run_id, core.instance)
        self._status_pub = publisher(session, self._status_key)
        self._seq_done = 0
        self._lost_once = False
        self._sent: dict[int, list] = {}  # step -> (publisher, payload) sent for it (-1: initial outputs)
        # declared last: the runner counts this service as up only once it can hear and speak
        self._token = session.liveliness().declare_token(topics.alive(run_id, core.instance))

    # --- publishing --------------------------------------------------------------------------------
    def _publish(self, outputs: list[tuple[str, Message]], step: int) -> None:
        cache = self._sent.setdefault(step, [])
        # fault injection for tests: lose the first outputs this service publishes on the wire (the
        # barrier's resend must recover them)
        lose = (bool(outputs) and not self._lost_once
                and os.environ.get("USVCOSIM_LOSE_INITIAL_OUTPUTS") == self.core.instance)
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
        """Answer a stalled barrier: publish again what this service produced for steps k-1 and k."""
        for step in (-1, k - 1, k):
            for pub, payload in self._sent.get(step, []):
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
            if self.last_tick is None or msg.header.step > self.last_tick.header.step:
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

        Lockstep: step k runs once its inputs (by stamp) are all here and tick k-1 has been issued
        (tick 0 for step 0): a service whose inputs are complete does not wait for tick k itself, so
        the plant -> controller -> plant loop takes two hops per step while the clock's barrier trails
        at most one step behind. The computed values are the same stamped inputs either way.
        Realtime: step k runs on tick k with the latest message per key.
        """
        if self.last_tick is None:
            return
        if not self._initial_sent:
            self._publish(self.core.initial_outputs(), -1)
            self._initial_sent = True
        while True:
            k = self.next_step
            if self.last_tick.mode == "lockstep":
                if k > self.last_tick.final_step or k > self.last_tick.header.step + 1:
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
            t0 = time.perf_counter_ns()
            outputs = self.core.step(k, inputs)
            self._publish(outputs, k)
            if self.core.in_barrier or k == 0:  # observers too, once: proves every route to them exists
                self._done(k, time.perf_counter_ns() - t0)
            self.next_step = k + 1
            for ks in [ks for ks in self.inbox if 0 < ks[1] < k - self.window]:
                del self.inbox[ks]
            for old in [s for s in self._sent if 0 <= s < k - 2]:
                del self._sent[old]

    def run(self) -> None:
        """Serve until the runner says stop (or goes away)."""
        self.status("ready")
        self.state = "running"
        idle_since = time.monotonic()
        while not self.stopped:
            timeout = self.idle_timeout_s
            if self._held:
                timeout = max(0.0, min(timeout, (self._held[0][0] - time.time_ns()) / 1e9))
            try:
                key, payload = self.q.get(timeout=timeout)
                idle_since = time.monotonic()
                self._handle(key, payload)
            except queue.Empty:
                if not self._held and time.monotonic() - idle_since >= self.idle_timeout_s:
                    raise ServiceFailed(f"{self.core.instance}: nothing received for {self.idle_timeout_s} s") from None
            if self._held:
                self._release_due()
            if not self.stopped:
                self._try_step()
        self._drain_after_stop()

    def _drain_after_stop(self, timeout_s: float = 5.0) -> None:
        """An observer may get the stop before the last messages of other links: finish those steps."""
        if self.core.in_barrier:
            return
        deadline = time.monotonic() + timeout_s
        self.stopped = False
        while self.core.counters.steps < self.stop_steps and time.monotonic() < deadline:
            try:
                key, payload = self.q.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                break
            self._handle(key, payload)
            self._try_step()
        self.stopped = True

    def close(self, state: str, detail: str = "") -> None:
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

    def _term(signum, frame):  # noqa: ARG001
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
        state, detail = "stopped", ""
        try:
            profile_dir = os.environ.get("USVCOSIM_PROFILE")  # developer aid: cProfile every service
            if profile_dir:
                import cProfile

                cProfile.runctx("adapter.run()", globals(), {"adapter": adapter},
                                f"{profile_dir}/{instance.replace('@', '.')}.prof")
            else:
                adapter.run()
        except BaseException as exc:  # report, then exit non-zero: the runner names us
            state, detail = "failed", f"{type(exc).__name__}: {exc}"
            code = exc.code if isinstance(exc, SystemExit) and isinstance(exc.code, int) else 1
            log.error("%s failed: %s", instance, detail)
        finally:
            try:
                core.finish()
            except Exception as exc:  # noqa: BLE001 (still close the session)
                state, detail, code = "failed", f"finish: {exc}", 1
            adapter.close(state, detail)
    return code
