"""A service's process: open each service's Zenoh session, build its core, serve them through their
adapters (services.runtime.adapter; several services of one process share a `Colocated`), report how
each ended, and end with the runner that started them. What `usvcosim service INSTANCE... ` runs."""

from __future__ import annotations

import logging
import os
import signal
import time
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from typing import Any

import zenoh

from usvcosim.contracts import topics
from usvcosim.contracts.messages import END_OF_RUN, ServiceState, ServiceStatus, encode
from usvcosim.services.core import Core
from usvcosim.services.runtime import priority
from usvcosim.services.runtime.adapter import ServiceAdapter
from usvcosim.services.runtime.clocks import frozen_heap
from usvcosim.services.runtime.colocated import Colocated
from usvcosim.services.runtime.faults import Faults
from usvcosim.services.runtime.gate import StepGate
from usvcosim.services.runtime.launcher import Bus
from usvcosim.services.runtime.session import publisher

log = logging.getLogger("usvcosim.service")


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


def serve(instances: Sequence[str], buses: Sequence[Bus], run_id: str, build: Callable[[str], Core],
          gate: Callable[[Core], StepGate], faults: Callable[[str], Faults] | None = None,
          owners: dict[str, str] | None = None, runner_wait_s: float = 60.0, scenario_digest: str = "") -> int:
    """Open a session per instance (its own bus credentials), build the cores with `build(instance)`,
    serve them in this process; the exit code says how it ended (the first failure's). A core that
    cannot be built is reported as failed, with why, before the process exits. Instances that share
    the process (more than one) hand each other their messages in memory (Colocated); each still
    ends on its own: a failed one reports and closes, the others serve on until the runner stops them,
    as separate processes would.

    Nothing is built before the run's runner is on the bus (its liveliness token; up to `runner_wait_s`):
    a core's files go into the run's folder, which the runner checks is empty before it declares itself.
    The runner starts its own services after that; services started by hand with it (compose starts
    every container at once) would otherwise write into the folder first and the runner refuse it."""
    from usvcosim.services.runtime.session import (
        ROUTER_WAIT_S,
        configure_runtime,
        open_linked,
        peer_config,
        runner_on_bus,
        wait_for_router,
    )

    name = "+".join(instances)
    serving: list[ServiceAdapter] = []

    def _term(signum: int, frame: Any) -> None:
        if serving:  # never raise into the middle of a step or an MCAP record
            for a in serving:
                a.terminate()
        else:
            raise SystemExit(143)

    signal.signal(signal.SIGTERM, _term)
    _die_with_parent()
    logging.basicConfig(level=logging.INFO, format=f"%(asctime)s {name} %(levelname)s %(message)s")
    fault_of = {i: faults(i) if faults else Faults() for i in instances}  # read once per service
    configure_runtime()
    with ExitStack() as stack:
        for endpoint in sorted({b.connect for b in buses}):  # compose: the router's container may not listen yet
            def waiting(why: str, at: str = endpoint) -> None:
                log.info("waiting for the Zenoh router at %s (%s), up to %g s", at, why, ROUTER_WAIT_S)

            why = wait_for_router(endpoint, ROUTER_WAIT_S, waiting)
            if why is not None:
                log.error("no Zenoh router answers at %s within %g s (%s): nothing was started", endpoint,
                          ROUTER_WAIT_S, why)
                return 1
        try:
            sessions = [stack.enter_context(open_linked(peer_config(b.connect, b.credentials, b.listen, b.peers),
                                                        len(b.peers)))
                        for b in buses]
        except zenoh.ZError as exc:  # the router refused the session (a wrong password) or went away
            log.error("cannot join the run at %s: %s", buses[0].connect, str(exc).split("  at /")[0])
            return 1
        if not runner_on_bus(sessions[0], run_id, runner_wait_s):
            log.error("no runner of run %s on the bus within %.0f s: nothing was started", run_id, runner_wait_s)
            return 1
        cores: list[Core] = []
        for instance, session in zip(instances, sessions, strict=True):
            try:
                fault_of[instance].check_build()
                cores.append(fault_of[instance].wrap_core(build(instance)))
            except Exception as exc:
                detail = f"{type(exc).__name__}: {exc}"
                log.error("%s failed to start: %s", instance, detail)
                _report_failed_start(session, run_id, instance, detail)
                for core in cores:
                    core.finish()
                return 1
        group = Colocated(cores, run_id) if len(cores) > 1 else None
        if group is not None:
            group.listen(sessions[0])
            stack.callback(group.close)
        for session, core in zip(sessions, cores, strict=True):
            serving.append(ServiceAdapter(session, core, run_id, gate(core), faults=fault_of[core.instance],
                                          owners=owners, group=group, scenario_digest=scenario_digest))
        priority.favour_receivers()  # realtime under SCHED_FIFO: Zenoh's threads, started with the sessions
        with frozen_heap():  # no collector pause of tens of ms in a step
            return _serve(serving)


def _serve(adapters: list[ServiceAdapter]) -> int:
    """The main loop over the process's adapters (one lock, one wake-up when they share a process)."""
    lock, wake = adapters[0].lock, adapters[0].wake
    observer = any(not a.inline for a in adapters)  # alone in its process (kinds.check_group)
    code = 0
    live = list(adapters)
    with lock:
        for a in live:
            a.status("ready")
    while live:
        ended: list[tuple[ServiceAdapter, BaseException | None]] = []
        waits = []
        with lock:
            for a in live:
                try:
                    wait = a.poll()
                except BaseException as exc:
                    ended.append((a, exc))
                    continue
                if wait is None:
                    ended.append((a, None))
                else:
                    waits.append(wait)
            if not ended:
                wake.clear()
        for a, failure in ended:
            live.remove(a)
            ended_code = _end(a, failure)  # every one ends, whatever the first one's code
            code = code or ended_code
        if live and not ended:
            if observer:
                time.sleep(min(waits))
            else:
                wake.wait(min(waits))
    return code


def _end(a: ServiceAdapter, failure: BaseException | None) -> int:
    """One service ends: an observer first works through its queue; then the core finishes and the
    status says how it ended. Its exit code (0: stopped)."""
    state: ServiceState = "stopped"
    detail, code = "", 0
    if failure is None:
        try:
            a.drain_after_stop()
        except BaseException as exc:
            failure = exc
    if failure is not None:
        state, detail = "failed", f"{type(failure).__name__}: {failure}"
        code = failure.code if isinstance(failure, SystemExit) and isinstance(failure.code, int) else 1
        log.error("%s failed: %s", a.core.instance, detail)
    elif a.stop_reason not in ("", END_OF_RUN):  # the run failed: say why here too (a participant by hand)
        log.warning("%s: the runner stopped the run: %s", a.core.instance, a.stop_reason)
        if a.stop_reason.startswith(f"{a.core.instance} failed:"):  # this one (refused, named by the runner)
            code = 1
    a.quiesce()
    try:
        a.core.finish(a.stop_steps)
    except Exception as e:
        state, detail, code = "failed", f"finish: {type(e).__name__}: {e}", 1
    a.close(state, detail)
    return code


def _report_failed_start(session: zenoh.Session, run_id: str, instance: str, detail: str) -> None:
    from usvcosim.contracts.messages import Header

    key = topics.status(run_id, instance)
    h = Header(run_id=run_id, source=instance, seq=0, step=0, sim_time_s=0.0, sent_ns=time.time_ns())
    msg = ServiceStatus(header=h, service=instance, pid=os.getpid(), state="failed", detail=detail)
    pub = publisher(session, key)
    pub.put(encode(msg))
    time.sleep(0.2)  # let it leave before the session closes
    pub.undeclare()
