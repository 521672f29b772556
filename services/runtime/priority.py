"""Scheduling of a realtime run's service processes (`deployment.realtime_priority`).

Every tick starts a burst of work in every process at once: the vessels' plants step and publish, and
the recorder and traffic decode and compute. On a host with fewer cores than busy processes, a state
sent early in the burst waits for the receiving process to get a core back, which is what made a
realtime run's transport several times Zenoh's own (bench_links.py). Under SCHED_FIFO the loop's
processes (every service that is not an observer) take a core as soon as a message wakes them, ahead
of the observers (the recorder, the live view) and of the runner, which keep normal scheduling: the
runner hosts the router and the clock, and measured with FIFO of its own the loop's transport was
worse, not better (a FIFO router's work then preempts the loop's).

The policy is set in the process's main thread before its Zenoh sessions open, so every thread
Zenoh and the adapters start afterwards inherits it; the threads already there are set too (not with
SCHED_RESET_ON_FORK: Linux resets a new thread by it as well, and Zenoh's threads came up normal).
Once its sessions are open, such a process puts every thread but its main one (Zenoh's, which take
the samples) a step above it and shortens its GIL switch interval (`favour_receivers`): a sample that
arrives while the main thread works off its step is taken then, not when the step ends.
Lockstep runs keep normal scheduling: they are paced by their inputs, not by the wall clock.

`deployment.idle_poll`: the same processes also hold a PM QoS request of 0 µs CPU wake-up latency
(/dev/cpu_dma_latency, open for the life of the process: Linux drops the request when it closes), so
idle CPUs poll instead of halting (README, "Realtime scheduling": on this 2-core VM the run's transport
p99 about a third lower and no misses at 100 Hz, measured with bench_links.py).
"""

from __future__ import annotations

import contextlib
import os
import resource
import sys
import threading
from collections.abc import Sequence
from pathlib import Path

from usvcosim.contracts.errors import InputError
from usvcosim.contracts.scenario import Scenario
from usvcosim.services import kinds

#: What `auto` asks for: above every normal process, below the kernel's own interrupt threads (50).
AUTO_PRIORITY = 20
CAP_SYS_NICE = 23
#: Linux's PM QoS device for the CPUs' wake-up latency (a 32-bit request in µs, held while open).
CPU_LATENCY = Path("/dev/cpu_dma_latency")
_held_latency: list[int] = []  # this process's open request (one at most)
#: A realtime loop process's GIL switch interval (Python's own is 5 ms): how long a sample that arrives
#: while the main thread works off its step waits for the GIL at most.
RECEIVE_SWITCH_S = 1e-4
_receivers: list[int] = []  # the priority favour_receivers gave this process's other threads


def allowed(priority: int) -> bool:
    """Whether this process may take SCHED_FIFO at `priority`: CAP_SYS_NICE in its effective set, or an
    RLIMIT_RTPRIO at least that high (`ulimit -r`). Root in a container without CAP_SYS_NICE may not."""
    if not hasattr(os, "sched_setscheduler"):
        return False
    try:
        soft, _ = resource.getrlimit(resource.RLIMIT_RTPRIO)
    except (AttributeError, OSError, ValueError):
        soft = 0
    if soft == resource.RLIM_INFINITY or soft >= priority:
        return True
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("CapEff:"):
                return bool(int(line.split()[1], 16) >> CAP_SYS_NICE & 1)
    except (OSError, ValueError, IndexError):
        pass
    return False


def wanted(scenario: Scenario, instances: Sequence[str], *, may: bool | None = None) -> int:
    """The SCHED_FIFO priority a process serving `instances` takes (0: normal scheduling). `may`: whether
    the host allows it (default: ask `allowed`); only `auto` asks."""
    setting = scenario.deployment.realtime_priority
    if scenario.simulation.mode != "realtime" or setting == 0:
        return 0
    if all(kinds.kind_of(i).observer for i in instances):
        return 0
    if setting == "auto":
        return AUTO_PRIORITY if (allowed(AUTO_PRIORITY) if may is None else may) else 0
    return setting


def check(scenario: Scenario, started: Sequence[str]) -> None:
    """Before a run starts the services `started` here: a number this host does not allow is the user's
    mistake (ValueError naming the key), and so is idle polling asked for where it cannot be had."""
    setting = scenario.deployment.realtime_priority
    if setting != "auto" and wanted(scenario, started) and not allowed(setting):
        raise InputError(f"deployment.realtime_priority = {setting}: this host does not allow SCHED_FIFO at that "
                         f"priority (it needs CAP_SYS_NICE or `ulimit -r` of at least {setting}); use \"auto\" or 0")
    if scenario.deployment.idle_poll == "on" and polls(scenario, started) and not os.access(CPU_LATENCY, os.W_OK):
        raise InputError(f"deployment.idle_poll = \"on\": this host does not let this user write {CPU_LATENCY} "
                         "(it needs root); use \"auto\" or \"off\"")


def polls(scenario: Scenario, instances: Sequence[str]) -> bool:
    """Whether a process serving `instances` asks for idle polling (`deployment.idle_poll`): realtime, a
    loop service among them, and not "off"."""
    return (scenario.simulation.mode == "realtime" and scenario.deployment.idle_poll != "off"
            and not all(kinds.kind_of(i).observer for i in instances))


def will_poll(scenario: Scenario, instances: Sequence[str]) -> bool:
    """Whether such a process tries to hold idle polling: it `polls`, and the host lets it or "on" asks."""
    return polls(scenario, instances) and (scenario.deployment.idle_poll == "on" or os.access(CPU_LATENCY, os.W_OK))


def hold_idle_poll() -> None:
    """Hold a PM QoS request of 0 µs wake-up latency for the rest of this process (OSError: refused)."""
    if not _held_latency:
        fd = os.open(CPU_LATENCY, os.O_WRONLY)
        os.write(fd, (0).to_bytes(4, sys.byteorder))
        _held_latency.append(fd)


def explain(scenario: Scenario) -> str:
    """What a realtime run of `scenario` started on this host gets, in words (`usvcosim validate`)."""
    setting = scenario.deployment.realtime_priority
    if scenario.simulation.mode != "realtime":
        return "lockstep: normal scheduling"
    loop = [i for i in kinds.service_instances(scenario) if not kinds.kind_of(i).observer]
    n = wanted(scenario, loop)
    idle = ", idle polling while they run" if will_poll(scenario, loop) else ""
    if n:
        return f"realtime: the loop's processes under SCHED_FIFO {n}{idle}, the observers' and the runner's normal"
    why = "realtime_priority 0" if setting == 0 else "realtime_priority auto: this host does not allow SCHED_FIFO"
    return f"realtime: normal scheduling ({why}){idle}"


def apply(priority: int) -> None:
    """Put this process (its threads now and every thread it starts later) under SCHED_FIFO at `priority`;
    0 leaves it alone. Raises OSError when the host refuses."""
    if priority <= 0:
        return
    policy = os.SCHED_FIFO
    param = os.sched_param(priority)
    os.sched_setscheduler(0, policy, param)  # the calling thread first: what it starts inherits it
    for tid in _threads():
        try:
            os.sched_setscheduler(tid, policy, param)
        except ProcessLookupError:  # ended meanwhile
            pass


def favour_receivers() -> int:
    """In a loop process under SCHED_FIFO p, once its sessions are open: every thread but the calling one
    (Zenoh's, which take the samples off the network) at p + 1, and the GIL switch interval at
    RECEIVE_SWITCH_S. A sample that arrives while the loop's steps hold both cores then takes a core at
    once and the GIL within 0.1 ms, instead of waiting for the step to end (README, "Realtime
    scheduling": transport p99 at 50 Hz about a third lower). Returns that priority; 0 where the process
    is not under SCHED_FIFO or the host refuses p + 1 (then nothing is changed)."""
    if not hasattr(os, "sched_getscheduler") or os.sched_getscheduler(0) != os.SCHED_FIFO:
        return 0
    mine = os.sched_getparam(0).sched_priority
    if mine >= 99:
        return 0
    me = threading.get_native_id()
    param = os.sched_param(mine + 1)
    others = [t for t in _threads() if t != me]
    try:
        for tid in others:
            try:
                os.sched_setscheduler(tid, os.SCHED_FIFO, param)
            except ProcessLookupError:  # ended meanwhile
                pass
    except PermissionError:  # an RLIMIT_RTPRIO of exactly p: leave them all at p
        for tid in others:
            with contextlib.suppress(OSError):
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(mine))
        return 0
    sys.setswitchinterval(RECEIVE_SWITCH_S)
    _receivers[:] = [mine + 1]
    return mine + 1


def take(scenario: Scenario, instances: Sequence[str]) -> str | None:
    """In a service process, before its first session: take what `wanted` says, and hold idle polling where
    `polls`. An explicit priority or "on" the host refuses is the user's mistake (ValueError); `auto` falls
    back (normal scheduling, idle states) and returns the warning to print."""
    warnings = []
    if will_poll(scenario, instances):
        try:
            hold_idle_poll()
        except OSError as exc:
            why = exc.strerror or str(exc)
            if scenario.deployment.idle_poll == "on":
                raise InputError(f"deployment.idle_poll = \"on\": {CPU_LATENCY} refused ({why})") from None
            warnings.append(f"deployment.idle_poll auto: {CPU_LATENCY} refused ({why}); the CPUs may idle")
    n = wanted(scenario, instances)
    if n:
        try:
            apply(n)
        except OSError as exc:
            why = exc.strerror or str(exc)
            if scenario.deployment.realtime_priority != "auto":
                raise InputError(f"deployment.realtime_priority = {n}: this host refused SCHED_FIFO ({why})") from None
            warnings.append(f"deployment.realtime_priority auto: SCHED_FIFO {n} refused ({why}); normal scheduling")
    return "; ".join(warnings) or None


def describe(pid: int = 0) -> str:
    """How a process (or thread) is scheduled: "SCHED_FIFO 20", or "normal"; after it ", receivers 21"
    where `favour_receivers` raised this process's other threads, ", idle polling" where it holds the
    wake-up latency request."""
    suffix = (f", receivers {_receivers[0]}" if pid == 0 and _receivers else "") + (
        ", idle polling" if pid == 0 and _held_latency else "")
    if not hasattr(os, "sched_getscheduler"):
        return "normal" + suffix
    policy = os.sched_getscheduler(pid) & ~getattr(os, "SCHED_RESET_ON_FORK", 0)
    if policy in (os.SCHED_FIFO, os.SCHED_RR):
        name = "SCHED_FIFO" if policy == os.SCHED_FIFO else "SCHED_RR"
        return f"{name} {os.sched_getparam(pid).sched_priority}{suffix}"
    return "normal" + suffix


def _threads() -> list[int]:
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return []
