"""Services in one process (contracts.scenario.Deployment): what joins their adapters
(services.runtime.adapter), one lock, one wake-up, the in-memory hand-over between them, and one
subscriber for the process per key expression they take from others."""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Sequence
from functools import partial
from typing import Any, Protocol

import zenoh

from usvcosim.contracts import topics
from usvcosim.contracts.messages import MalformedMessage, Message
from usvcosim.services.core import Core
from usvcosim.services.kinds import decode

log = logging.getLogger("usvcosim.service")


class Member(Protocol):
    """What Colocated needs of a service's adapter."""

    core: Core

    def deliver(self, key: str, msg: Message, payload: bytes, arrived_ns: int | None = None) -> None: ...

    def malformed(self, key: str, detail: str) -> None: ...

    def send_done(self, k: int, compute_ns: int, also: list[str] | None = None) -> None: ...


class Colocated:
    """Services in one process (contracts.scenario.Deployment): one lock and one wake-up for all, and
    what one publishes reaches the others in memory, the message object itself, in the order it was
    published. They never subscribe to each other's keys on the bus, so a message is not received
    twice; it is still put there for everyone else. Deliveries queue here and are worked off by
    whichever thread holds the lock (a plant's state steps its controller, whose command steps the
    plant, ...: a loop, never a recursion).

    What comes from other processes is heard once for the process too: one subscriber per key
    expression the members subscribe to (on the first member's session; every participant may
    subscribe to the run), decoded once and handed to each member that subscribed to it, in the order
    they joined. Two members of a vessel's process that read the other vessel's state (its controller
    and COLAV) used to receive and decode it on a session each: two transmissions from the sender, two
    wake-ups and two decodings here.

    The runner's messages (ticks, stop) reach the process once, through the group's own subscriber,
    and each member in step order, each only once what the one before it published has been
    delivered: in realtime a tick steps COLAV, then the controller with that COLAV output, then the
    plant with that command (one Zenoh wake-up per tick for the process, not one per service).

    A delivery runs in the receiver's name: what it raises fails the receiver, not the sender."""

    def __init__(self, cores: Sequence[Core], run_id: str):
        self.lock = threading.Lock()
        self.wake = threading.Event()
        self.local_keys = frozenset(k for c in cores for k in c.publications())
        self.relayed_keys = frozenset((topics.tick(run_id), topics.control(run_id)))
        self.members: list[Member] = []
        self._routes: dict[str, list[Member]] = {}
        self._pending: deque[tuple[Member, str, Message, bytes, int | None]] = deque()  # (.., arrival time)
        self._relayed: deque[tuple[Member, str, Message, bytes, int | None]] = deque()
        self._session: zenoh.Session | None = None
        self._remote: dict[str, list[Member]] = {}  # key expression -> the members subscribed to it
        self._topics: dict[str, str] = {}  # key -> its topic (what it decodes as)
        self._flushing = False
        self._subscribers: list[Any] = []
        self._dones: dict[int, list[tuple[Member, int]]] = {}  # realtime: step -> who finished it

    def listen(self, session: zenoh.Session) -> None:
        """Subscribe to the runner's messages for every member (before any member is up)."""
        self._session = session
        self._subscribers = [session.declare_subscriber(k, self._on_runner) for k in sorted(self.relayed_keys)]

    def subscribe(self, member: Member, patterns: list[str]) -> None:
        """A member's subscriptions to other processes' keys, through the process's one subscriber per
        key expression (declared with the first member that needs it)."""
        if self._session is None:
            raise RuntimeError("Colocated.listen comes first")
        for pattern in patterns:
            members = self._remote.get(pattern)
            if members is None:
                members = self._remote[pattern] = []
                self._subscribers.append(self._session.declare_subscriber(
                    pattern, partial(self._on_remote, members=members)))
            if member not in members:
                members.append(member)

    def _on_remote(self, sample: zenoh.Sample, *, members: list[Member]) -> None:
        """A sample from another process, on a Zenoh thread: its arrival stamped first (the transport ends
        where Zenoh hands it over), decoded once, queued for each member subscribed to it, worked off."""
        arrived_ns = time.time_ns()
        key = str(sample.key_expr)
        if key in self.local_keys or key in self.relayed_keys:  # a wildcard also matches what comes in memory
            return
        payload = sample.payload.to_bytes()
        topic = self._topics.get(key)
        if topic is None:  # worked out once per key
            topic = self._topics[key] = topics.topic_of(key)
        try:
            msg: Message | None = decode(topic, payload)
        except MalformedMessage as exc:
            msg, detail = None, str(exc)
        with self.lock:
            if msg is None:
                for a in members:
                    a.malformed(key, detail)
                return
            self._pending.extend((a, key, msg, payload, arrived_ns) for a in members)
            self.flush()

    def _on_runner(self, sample: zenoh.Sample) -> None:
        key, payload = str(sample.key_expr), sample.payload.to_bytes()
        try:
            msg = decode(topics.parse(key).topic, payload)
        except (MalformedMessage, ValueError) as exc:
            log.warning("refused a message on %s (malformed): %s", key, exc)
            return
        with self.lock:
            self._relayed.extend((a, key, msg, payload, None) for a in self.members)
            self.flush()

    def route(self, key: str, msg: Message, payload: bytes) -> None:
        receivers = self._routes.get(key)
        if receivers is None:
            receivers = self._routes[key] = [a for a in self.members
                                             if any(topics.matches(p, key) for p in a.core.subscriptions())]
        for a in receivers:
            self._pending.append((a, key, msg, payload, None))

    def join(self, adapter: Member) -> None:
        self.members.append(adapter)
        self._routes.clear()

    def flush(self) -> None:
        """Deliver what is queued, and what those deliveries publish, until nothing is (lock held): what
        the members published first, the next member's share of a runner's message after that."""
        if self._flushing:
            return
        self._flushing = True
        try:
            while self._pending or self._relayed:
                a, key, msg, payload, arrived_ns = (self._pending or self._relayed).popleft()
                a.deliver(key, msg, payload, arrived_ns)
        finally:
            self._flushing = False
        if self._dones:
            self._send_dones()

    def done_later(self, adapter: Member, k: int, compute_ns: int) -> None:
        """Realtime: a member finished step k; one `done` for every member that did goes out once the
        deliveries are worked off (StepDone.also): a put per tick for the process, not per service."""
        self._dones.setdefault(k, []).append((adapter, compute_ns))

    def _send_dones(self) -> None:
        dones, self._dones = self._dones, {}
        for k, who in sorted(dones.items()):
            (first, compute_ns), rest = who[0], who[1:]
            first.send_done(k, compute_ns, [a.core.instance for a, _ in rest])

    def close(self) -> None:
        for sub in self._subscribers:
            sub.undeclare()
        self._subscribers = []
