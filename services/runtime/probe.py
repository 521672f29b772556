"""The runner's clock probe: how far each service's clock is from the runner's, measured by a ping
exchange (NTP's estimate) at the start of a run and every PROBE_EVERY_S, published on the bus as
contracts.messages.ClockOffsets, so the recording and the live view hold it beside the latencies it
corrects (a latency across hosts is only as honest as this offset).

One exchange: t1 = the runner's clock when the query leaves, t = the service's clock in its reply,
t2 = the runner's clock when the reply is in; offset = t - (t1 + t2) / 2, known to +- (t2 - t1) / 2.
Of EXCHANGES exchanges the one with the shortest round trip is kept (the least queueing).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import zenoh
from pydantic import ValidationError

from usvcosim.contracts import topics
from usvcosim.contracts.messages import ClockOffsets, Header, HostClock, PingAnswer, encode
from usvcosim.services.runtime.session import publisher

PROBE_EVERY_S = 5.0
EXCHANGES = 3
TIMEOUT_S = 0.5


def offset_of(t1_ns: int, t_service_ns: int, t2_ns: int) -> tuple[float, float]:
    """(offset ms, round trip ms) of one exchange."""
    return (t_service_ns - (t1_ns + t2_ns) / 2) / 1e6, (t2_ns - t1_ns) / 1e6


class ClockProbe:
    """A thread of the runner: probes every service, publishes what it measured, keeps the largest
    |offset| seen (summary.json) until stop()."""

    def __init__(self, session: zenoh.Session, run_id: str, services: list[str], step_s: float,
                 completed_steps: Callable[[], int], every_s: float = PROBE_EVERY_S):
        self.session = session
        self.run_id = run_id
        self.services = services
        self.step_s = step_s
        self.completed_steps = completed_steps
        self.every_s = every_s
        self.max_abs_offset_ms: float | None = None
        self.probes = 0
        self._pub = publisher(session, topics.clock_offset(run_id))
        self._seq = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="clock-probe", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2 * TIMEOUT_S * EXCHANGES + 1.0)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.probe()
            except zenoh.ZError:  # the session is closing
                return
            self._stop.wait(self.every_s)

    def _exchange(self, service: str) -> tuple[str, float, float] | None:
        """(host, offset ms, rtt ms) of the best of EXCHANGES exchanges, None if it does not answer."""
        best: tuple[str, float, float] | None = None
        for _ in range(EXCHANGES):
            t1 = time.time_ns()
            for reply in self.session.get(topics.ping(self.run_id, service), timeout=TIMEOUT_S):
                t2 = time.time_ns()
                if reply.ok is None:
                    continue
                try:
                    answer = PingAnswer.model_validate_json(reply.ok.payload.to_bytes())
                except ValidationError:
                    continue  # an external participant with a ping of its own
                host, t = answer.host, answer.time_ns
                offset, rtt = offset_of(t1, t, t2)
                if best is None or rtt < best[2]:
                    best = (host, offset, rtt)
                break
        return best

    def probe(self) -> list[HostClock]:
        clocks = []
        for service in self.services:
            if self._stop.is_set():
                break
            found = self._exchange(service)
            if found is not None:
                host, offset, rtt = found
                clocks.append(HostClock(service=service, host=host, offset_ms=round(offset, 4), rtt_ms=round(rtt, 4)))
        if clocks:
            self._seq += 1
            k = self.completed_steps()
            h = Header(run_id=self.run_id, source="runner", seq=self._seq, step=k,
                       sim_time_s=round(k * self.step_s, 9), sent_ns=time.time_ns())
            self._pub.put(encode(ClockOffsets(header=h, clocks=clocks)))
            self.probes += 1
            worst = max(abs(c.offset_ms) for c in clocks)
            self.max_abs_offset_ms = worst if self.max_abs_offset_ms is None else max(self.max_abs_offset_ms, worst)
        return clocks
