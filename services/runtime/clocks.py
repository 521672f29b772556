"""The master clocks: lockstep (a barrier, confirmed every report_every-th step) and realtime (ticks
paced to the wall clock). Each publishes ClockTicks and takes the barrier members' `done` from the
supervisor, which raises on any failure; what they measure goes into `ClockStats`.

Lockstep: once every barrier member has reported `done` for step r (every report_every-th step N,
and the final one), the clock lets steps up to r + 2N - 1 run (N = 1: step k only after k-1 is
reported); step 0 runs alone and waits for the observers too (their done proves that every
publisher reaches them). A barrier silent for 0.5 s is asked to re-send (`resend = true`): a message
published before a peer route existed is recovered, receivers keep one message per stamp; silent
for barrier_timeout_s, the run fails naming who is missing.

Realtime: step 0 runs as in lockstep, with everyone (observers too) and resends, so that no state
is published before its route to the recorder and the live view exists; then tick k (k >= 1) is sent
at t0 + k * step_s / real_time_factor (sleep, then spin the last 0.5 ms); measured: tick jitter, step
wall time (tick to last done), deadline misses (a barrier member not done with step k when tick k+1
is due).
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

import zenoh

from usvcosim.contracts import topics
from usvcosim.contracts.messages import ClockMode, ClockTick, DeadlineMiss, Header, encode
from usvcosim.contracts.scenario import Simulation
from usvcosim.services.runtime.session import publisher
from usvcosim.services.runtime.supervisor import RunFailed, Supervisor

Progress = Callable[[int, int], None]


@contextmanager
def frozen_heap() -> Iterator[None]:
    """What exists when a run starts stepping is left out of the cyclic garbage collector's passes
    until it ends (gc.freeze): a full collection then scans only what the run made since, not the
    interpreter's, Zenoh's, numpy's and pydantic's start-up objects. Measured in a 50 Hz realtime run
    with a vessel's three services in one process: full collections of 32-74 ms (ticks 20 ms
    apart, so deadline misses) down to 1-3 ms. Garbage is collected first, and the objects are
    handed back to the collector at the end (a long-lived process, a campaign's worker, runs many)."""
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


@dataclass
class ClockStats:
    steps_done: int = 0
    wall_s: float = 0.0
    step_wall_ns: list[int] = field(default_factory=list)
    tick_jitter_ns: list[int] = field(default_factory=list)
    deadline_misses: int = 0
    resends: int = 0


class TickSender:
    """The clock's publisher: ClockTicks with the clock's own sequence numbers, and deadline misses."""

    def __init__(self, session: zenoh.Session, run_id: str, sim: Simulation):
        self.run_id = run_id
        self.sim = sim
        self._pub = publisher(session, topics.tick(run_id))
        self._miss_pub = publisher(session, topics.deadline_miss(run_id))
        self._seq = 0
        self._miss_seq = 0

    def _header(self, seq: int, k: int) -> Header:
        return Header(run_id=self.run_id, source="clock", seq=seq, step=k, sim_time_s=round(k * self.sim.step_s, 9),
                      sent_ns=time.time_ns())

    def missed(self, k: int, services: list[str]) -> None:
        """An event on the bus (recorded, live): these barrier members were not done with step k in time."""
        self._miss_seq += 1
        self._miss_pub.put(encode(DeadlineMiss(header=self._header(self._miss_seq, k), services=services)))

    def __call__(self, k: int, mode: ClockMode, horizon: int, report_every: int = 1, resend: bool = False) -> None:
        self._seq += 1
        h = self._header(self._seq, k)
        self._pub.put(encode(ClockTick(header=h, mode=mode, final_step=self.sim.steps - 1,
                                       horizon=horizon, report_every=report_every, resend=resend)))



class _Clock:
    """What both clocks share: the tick sender, the supervisor's `done`s, who is waited for."""

    def __init__(self, tick: TickSender, supervisor: Supervisor, sim: Simulation, everyone: list[str],
                 barrier: list[str]):
        self.tick = tick
        self.supervisor = supervisor
        self.sim = sim
        self.everyone = everyone
        self.barrier = barrier
        self.stats = ClockStats()

    def _await(self, waiting: set[str], target: int, tick_step: int, horizon: int, every: int, stall_s: float,
               early: dict[int, set[str]]) -> None:
        """Wait for the `done` of step `target` from everyone in `waiting`. A silence of `stall_s` asks
        everyone to publish again from the last confirmed step on (a message sent before a peer route
        existed is recovered); after barrier_timeout_s the run fails naming who is missing. A `done` of a
        later report step is kept in `early`."""
        sim = self.sim
        final = sim.steps - 1
        deadline = time.monotonic() + sim.barrier_timeout_s
        stall = stall_s
        while waiting:
            done = self.supervisor.next_done(max(0.01, min(stall, deadline - time.monotonic())))  # not past it
            if done is None:
                self.tick(tick_step, "lockstep", horizon, every, resend=True)
                self.stats.resends += 1
                # each silence waits twice the last before asking again: over a slow link a resend (every
                # output of the window again) takes long to go through, and resends at a fixed interval
                # would crowd out what they resend until nothing else gets through
                stall = min(2 * stall, sim.barrier_timeout_s / 4)
                if time.monotonic() > deadline:
                    # name who does not answer at all (frozen), else a core that has not returned from
                    # its step (the others wait for its outputs), else the first of those waited for. A
                    # silent observer comes first: its full queue holds up the members that publish to
                    # it, so they go silent too, while nothing a member does can hold an observer up
                    observers = [i for i in self.everyone if i not in self.barrier]
                    asked = observers + sorted(waiting) + [i for i in self.barrier if i not in waiting]
                    answered = self.supervisor.ping(asked)
                    silent = [n for n in asked if n not in answered]
                    stuck = max(((b.for_s, b.step, n) for n, b in answered.items() if b is not None), default=None)
                    if silent:
                        who, why = silent[0], "; its process does not answer"
                    elif stuck is not None and stuck[0] >= stall_s:
                        for_s, step, who = stuck
                        why = f"; its step {step} has not returned for {for_s:g} s"
                    else:
                        who, why = sorted(waiting)[0], ""
                    raise RunFailed(who, f"no answer to step {target} within {sim.barrier_timeout_s} s (lockstep "
                                    f"barrier timeout{why}){self.supervisor.shared(who)}")
                continue
            if done.header.step == target:
                waiting.difference_update(self.supervisor.done_by(done))
            elif done.header.step > target and ClockTick.is_report_step(done.header.step, every, final):
                early.setdefault(done.header.step, set()).update(self.supervisor.done_by(done))


class LockstepClock(_Clock):
    STALL_S = 0.5
    #: Step 0 waits for everyone once; a message published before its route was up is the usual stall
    #: there, so the resend comes sooner.
    FIRST_STALL_S = 0.1

    def run(self, progress: Progress | None = None) -> ClockStats:
        n = self.sim.steps
        final = n - 1
        every = self.sim.report_every
        early: dict[int, set[str]] = {}  # dones for a later report step than the one awaited
        confirmed, horizon, target = -1, 0, 0  # step 0 alone first, with the observers too
        t_start = t_prev = time.perf_counter_ns()
        last_window_s = 0.0
        while confirmed < final:
            self.tick(max(confirmed, 0), "lockstep", horizon, every)
            members = self.everyone if target == 0 else self.barrier
            # a silence is a stall once it is longer than twice what the last window took (a slow link)
            stall = self.FIRST_STALL_S if target == 0 else max(self.STALL_S, 2 * last_window_s)
            self._await(set(members) - early.pop(target, set()), target, max(confirmed, 0), horizon, every, stall,
                        early)
            now = time.perf_counter_ns()
            last_window_s = (now - t_prev) / 1e9
            window = target - confirmed
            self.stats.step_wall_ns.extend([(now - t_prev) // window] * window)  # mean step wall per window
            self.stats.wall_s = (now - t_start) / 1e9
            t_prev = now
            confirmed = target
            self.stats.steps_done = self.supervisor.completed_steps = confirmed + 1
            target = min(final, (confirmed // every + 1) * every)  # the next step with is_report_step
            horizon = min(final, confirmed + 2 * every - 1)  # report_every = 1: step k after k-1 is confirmed
            if progress:
                progress(self.stats.steps_done, n)
        return self.stats


class RealtimeClock(_Clock):
    SPIN_S = 0.0005

    def __init__(self, tick: TickSender, supervisor: Supervisor, sim: Simulation, everyone: list[str],
                 barrier: list[str]):
        super().__init__(tick, supervisor, sim, everyone, barrier)
        self._outstanding: dict[int, set[str]] = {}
        self._sent_at: dict[int, int] = {}

    def _drain(self, until: float) -> None:
        """Take `done`s until the perf_counter time `until`."""
        while (remaining := until - time.perf_counter()) > 0:
            done = self.supervisor.next_done(min(remaining, 0.5))
            if done is None or done.header.step not in self._outstanding:
                continue
            waiting = self._outstanding[done.header.step]
            waiting.difference_update(self.supervisor.done_by(done))
            if not waiting:
                s = done.header.step
                self.stats.step_wall_ns.append(time.perf_counter_ns() - self._sent_at[s])
                del self._outstanding[s]

    def run(self, progress: Progress | None = None) -> ClockStats:
        n = self.sim.steps
        period = self.sim.step_s / self.sim.real_time_factor
        t0 = time.perf_counter_ns()
        self.tick(0, "lockstep", 0, 1)  # step 0 with everyone: every route is up before the pacing starts
        self._await(set(self.everyone), 0, 0, 0, 1, LockstepClock.FIRST_STALL_S, {})
        self.stats.step_wall_ns.append(time.perf_counter_ns() - t0)
        self.stats.steps_done = self.supervisor.completed_steps = 1
        if progress:
            progress(1, n)
        start = time.perf_counter()  # tick k is due k periods after step 0 was confirmed
        for k in range(1, n):
            target = start + k * period
            self._drain(target - self.SPIN_S)
            while time.perf_counter() < target:  # spin the last half millisecond
                pass
            now = time.perf_counter()
            self.stats.tick_jitter_ns.append(int((now - target) * 1e9))
            for s in sorted(s for s in self._outstanding if s < k):
                late = self._outstanding.pop(s)
                self.stats.deadline_misses += len(late)
                self.tick.missed(s, sorted(late))
            self._sent_at[k] = time.perf_counter_ns()
            self.tick(k, "realtime", k)
            self._outstanding[k] = set(self.barrier)
            self.stats.steps_done = self.supervisor.completed_steps = k + 1
            if progress:
                progress(k + 1, n)
        self._drain(start + n * period)
        self.stats.wall_s = time.perf_counter() - start
        self._drain(time.perf_counter() + 0.5)
        last = set(self._outstanding.get(n - 1, ()))
        for s, late in sorted(self._outstanding.items()):
            self.stats.deadline_misses += len(late)
            self.tick.missed(s, sorted(late))
        self._await_last(n - 1, last)
        return self.stats

    #: After the last tick: how long the last step's late `done`s are waited for once none comes at all.
    LAST_PATIENCE_S = 5.0
    #: ... and at most (what the stop protocol gives a service that shows it works on).
    LAST_WAIT_S = 120.0

    def _await_last(self, k: int, waiting: set[str]) -> None:
        """The members late for the last step (counted as misses already), waited for while their `done`s
        keep coming - of any step: a backlog over a slow link drains, seconds behind. What each sent before
        its last done (its last telemetry) is then on its way ahead of the observers' stop."""
        deadline = time.perf_counter() + self.LAST_WAIT_S
        heard = time.perf_counter()
        while waiting and (now := time.perf_counter()) < deadline and now - heard < self.LAST_PATIENCE_S:
            done = self.supervisor.next_done(min(0.5, deadline - now))
            if done is None:
                continue
            heard = time.perf_counter()
            if done.header.step >= k:
                waiting.difference_update(self.supervisor.done_by(done))
