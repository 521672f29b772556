"""Link emulation in the middleware (tc netem is not available): delay, jitter, loss (Bernoulli or
bursty Gilbert-Elliott), rate limit and reordering per logical link, applied at the receiver.

Logical links (contracts.scenario.LINK_NAMES; which of its inputs cross which, each service kind
says in its registration, usvcosim.services.kinds):
* `nav`       the plant's state of a vessel -> that vessel's controller / COLAV (every vessel for the
              central ones);
* `radio`     another vessel's state -> a per-vessel controller / COLAV, and the obstacle tracks
              relayed to every vessel but the first (which senses them), composed with `sensor`;
* `actuator`  controller -> plant;
* `sensor`    traffic -> COLAV;
* `colav`     COLAV -> controller.
The recorder sees the ground truth, never through a link.

lockstep (deterministic): delays are simulated time quantised to the step, round(delay / step_s);
a message stamped s "arrives" at step s + delay + jitter(s) and the receiver, in step k, reads the
newest message that has arrived, was not lost and passed the rate limit. Every decision is a pure
function of (seed, link, key, s) (splitmix64), the same in every process, so distributed and
--in-process runs agree. The initial state (stamp 0) is known to everyone at t = 0. Without
reordering, arrival steps never decrease along the stamps.
realtime: the same draws, in wall-clock time on top of the real transport (`RealtimeLink`).
"""

from __future__ import annotations

import heapq
import math
import zlib
from dataclasses import dataclass, field

from usvcosim.contracts import topics
from usvcosim.contracts.messages import LinkSamples, Message
from usvcosim.contracts.scenario import LINK_NAMES, Link, Scenario
from usvcosim.services.kinds import link_names

_MASK = (1 << 64) - 1


def _splitmix(x: int) -> int:
    x = (x + 0x9E3779B97F4A7C15) & _MASK
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _MASK
    return x ^ (x >> 31)


def uniform(*parts: int) -> float:
    """A deterministic uniform draw in [0, 1) from integer parts."""
    h = 0x12345678
    for p in parts:
        h = _splitmix(h ^ (p & _MASK))
    return (h >> 11) / float(1 << 53)


#: Latency samples a receiver keeps per link for the summary (the newest).
SAMPLES_KEPT = 20000


@dataclass
class LinkStats:
    messages: int = 0
    dropped: int = 0
    latencies_ms: list[float] = field(default_factory=list)
    transport_ms: list[float] = field(default_factory=list)

    def in_flight_at_end(self, transport_ms: float) -> None:
        """A message still inside its emulated delay when the receiver's last step ran: delivered to no
        step, so not one of the link's messages (and its transport sample goes with it)."""
        self.messages -= 1
        for i in range(len(self.transport_ms) - 1, -1, -1):
            if self.transport_ms[i] == transport_ms:
                del self.transport_ms[i]
                break

    def samples(self) -> LinkSamples:
        return LinkSamples(messages=self.messages, dropped=self.dropped, latencies_ms=self.latencies_ms[-SAMPLES_KEPT:],
                           transport_ms=self.transport_ms[-SAMPLES_KEPT:])


class KeyChannel:
    """One (receiver, key) pair through one or more links: which stamps are delivered when."""

    def __init__(self, links: list[tuple[int, Link]], seed: int, key: str, step_s: float):
        self.links = links
        self.seed = seed
        k = topics.parse(key)  # the draws must not depend on the run id: same seed, same losses
        self.key_id = zlib.crc32(f"{k.service}/{k.vessel}/{k.topic}".encode())
        self.h = step_s
        self._arrival: dict[int, int | None] = {0: 0}  # stamp -> arrival step (None: lost / not sent)
        self._last_arrival = 0
        self._decided = 0
        self._bad = {i: False for i, _ in links}  # Gilbert-Elliott state per link
        self.stats = LinkStats()

    def _draw(self, s: int) -> tuple[bool, int, float] | None:
        """The fate of the message stamped s over all links: None if the rate limit does not send it,
        else (lost, delay in whole steps, delay in seconds). Counts it."""
        lost, steps, seconds = False, 0, 0.0
        for idx, link in self.links:
            base = (self.seed, idx, self.key_id, s)
            if link.rate_hz and s % max(1, int(round(1.0 / (link.rate_hz * self.h)))):
                return None  # not sent: the rate limit, not a loss
            if link.loss > 0.0 and self._lost(idx, link, base):
                lost = True
            jitter = jitter_value(link, uniform(*base, 3), uniform(*base, 4)) if link.jitter_s > 0.0 else 0.0
            steps += int(round(link.delay_s / self.h)) + int(round(jitter / self.h))
            seconds += link.delay_s + jitter
        self.stats.messages += 1
        self.stats.dropped += int(lost)
        return lost, steps, seconds

    def _decide(self, s: int) -> int | None:
        fate = self._draw(s)
        if fate is None or fate[0]:
            return None
        arrival = s + fate[1]
        if not self.reorder:
            arrival = max(arrival, self._last_arrival)
            self._last_arrival = arrival
        return arrival

    def _lost(self, idx: int, link: Link, base: tuple) -> bool:
        u = uniform(*base, 1)
        if link.loss_model == "bernoulli":
            return u < link.loss
        # Gilbert-Elliott: bad state loses everything; mean burst = burst_length messages
        p_bg = 1.0 / max(link.burst_length, 1.0)
        p_gb = link.loss * p_bg / max(1.0 - link.loss, 1e-9)
        v = uniform(*base, 2)
        self._bad[idx] = (v >= p_bg) if self._bad[idx] else (v < p_gb)
        return self._bad[idx]

    def realtime(self, s: int) -> float | None:
        """Realtime: the emulated delay in seconds for the message stamped s, None if lost or rate-limited."""
        fate = self._draw(s)
        return None if fate is None or fate[0] else fate[2]

    @property
    def reorder(self) -> bool:
        return all(link.reorder for _, link in self.links)

    def arrival(self, s: int) -> int | None:
        while self._decided < s:
            self._decided += 1
            self._arrival[self._decided] = self._decide(self._decided)
        return self._arrival.get(s)

    def delivered_stamp(self, k: int) -> int:
        """The newest stamp s <= k that has arrived by step k (0 at least)."""
        self.arrival(k)
        best = 0
        for s in range(k, max(-1, k - 100_000), -1):
            a = self._arrival.get(s)
            if a is not None and a <= k:
                best = s
                # an older stamp cannot be newer than this one: done (reordering only delays)
                break
        return best


def jitter_value(link: Link, u1: float, u2: float) -> float:
    """Extra delay in seconds from two uniform draws: uniform [0, j), |normal(0, j)|, exponential(mean j)."""
    j = link.jitter_s
    if link.jitter_distribution == "uniform":
        return u1 * j
    if link.jitter_distribution == "exponential":
        return -j * math.log(max(1.0 - u1, 1e-12))
    return abs(j * math.sqrt(-2.0 * math.log(max(u1, 1e-12))) * math.cos(2.0 * math.pi * u2))


def history_window(scenario: Scenario) -> int:
    """Steps of message history a receiver keeps: the longest delay plus ten jitters, at least 1
    (lockstep needs reach back one step without links)."""
    if not scenario.links:
        return 1
    h = scenario.simulation.step_s
    worst = sum(link.delay_s + 10.0 * link.jitter_s for link in scenario.links.values())
    return max(1, int(math.ceil(worst / h)) + 5)


class LinkPolicy:
    """The links of one receiving service (shared by the Zenoh adapter and the in-process executor)."""

    def __init__(self, scenario: Scenario, receiver: str):
        self.scenario = scenario
        self.receiver = receiver
        self.step_s = scenario.simulation.step_s
        self.seed = scenario.simulation.seed
        self._channels: dict[str, KeyChannel | None] = {}
        self._labels: dict[str, str] = {}
        #: (link, key, stamp used, step, latency ms, transport ms) per delivery, while a telemetry reader
        #: wants them (services.runtime.telemetry turns them into contracts.messages.Delivery; None: not kept)
        self.deliveries: list[tuple[str, str, int, int, float, float | None]] | None = None

    def names(self, key: str) -> list[str]:
        """The configured links a message on `key` crosses to this receiver."""
        return [n for n in link_names(self.receiver, topics.parse(key), self.scenario) if n in self.scenario.links]

    def label(self, key: str) -> str:
        """The link name(s) of `key`, `sensor+radio` for a composed path."""
        label = self._labels.get(key)
        if label is None:
            label = self._labels[key] = "+".join(self.names(key))
        return label

    def channel(self, key: str) -> KeyChannel | None:
        if key not in self._channels:
            names = self.names(key)
            links = [(LINK_NAMES.index(n), self.scenario.links[n]) for n in names]
            self._channels[key] = KeyChannel(links, self.seed, key, self.step_s) if links else None
        return self._channels[key]

    def stamp(self, key: str, wanted: int) -> int:
        """The stamp a need (key, wanted) resolves to (wanted itself without a link)."""
        ch = self.channel(key)
        return wanted if ch is None else ch.delivered_stamp(wanted)

    def record(self, key: str, wanted: int, used: int) -> None:
        """Telemetry once per executed step: the age of what was used, in simulated ms."""
        ch = self.channel(key)
        if ch is not None:
            self.delivered(ch, key, used, wanted, round((wanted - used) * self.step_s * 1000.0, 6))

    def delivered(self, ch: KeyChannel, key: str, stamp: int, step: int, latency_ms: float,
                  transport_ms: float | None = None) -> None:
        """One delivery (lockstep: the age of what step `step` used; realtime: a held message released):
        into the link's samples, and into the telemetry log while it is kept."""
        ch.stats.latencies_ms.append(latency_ms)
        if self.deliveries is not None:
            self.deliveries.append((self.label(key), key, stamp, step, latency_ms, transport_ms))

    def samples(self) -> dict[str, LinkSamples]:
        """Per link name (`sensor+radio` for a composed path): messages, dropped, latency samples (ms)."""
        out: dict[str, LinkStats] = {}
        for key, ch in self._channels.items():
            if ch is None:
                continue
            agg = out.setdefault(self.label(key), LinkStats())
            agg.messages += ch.stats.messages
            agg.dropped += ch.stats.dropped
            agg.latencies_ms += ch.stats.latencies_ms
            agg.transport_ms += ch.stats.transport_ms
        return {n: s.samples() for n, s in out.items()}


class HeldMessages:
    """Realtime link emulation: messages kept until their emulated delay has passed (wall clock, ns).
    Without reordering a key's release times never decrease, so its messages leave in order."""

    def __init__(self) -> None:
        self._heap: list[tuple[int, int, str, Message, float]] = []
        self._n = 0
        self._last_release: dict[str, int] = {}

    def __bool__(self) -> bool:
        return bool(self._heap)

    def hold(self, key: str, msg: Message, ch: KeyChannel, now_ns: int) -> None:
        """Measure the transport, draw the emulated fate and keep the message (or drop it)."""
        transport_ms = round((now_ns - msg.header.sent_ns) / 1e6, 4)
        ch.stats.transport_ms.append(transport_ms)
        delay = ch.realtime(msg.header.step)
        if delay is None:
            return
        release = now_ns + int(delay * 1e9)
        if not ch.reorder:
            release = max(release, self._last_release.get(key, 0))
            self._last_release[key] = release
        self._n += 1
        heapq.heappush(self._heap, (release, self._n, key, msg, transport_ms))

    def held(self) -> list[tuple[str, float]]:
        """(key, transport ms) of every message still held."""
        return [(key, transport) for _, _, key, _, transport in self._heap]

    def next_release_ns(self) -> int | None:
        return self._heap[0][0] if self._heap else None

    def due(self, now_ns: int) -> list[tuple[str, Message, float]]:
        """The messages whose release time has come, oldest first, with their transport latency (ms)."""
        out = []
        while self._heap and self._heap[0][0] <= now_ns:
            _, _, key, msg, transport_ms = heapq.heappop(self._heap)
            out.append((key, msg, transport_ms))
        return out
