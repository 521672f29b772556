"""A service's process: open the Zenoh session, build the core, serve it through its adapter
(services.runtime.adapter), report how it ended, and end with the runner that started it. What
`usvcosim service INSTANCE ...` runs."""

from __future__ import annotations

import logging
import os
import signal
import time
from collections.abc import Callable
from typing import Any

import zenoh

from usvcosim.contracts import topics
from usvcosim.contracts.messages import ServiceStatus, encode
from usvcosim.services.core import Core
from usvcosim.services.runtime.adapter import ServiceAdapter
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


def serve(instance: str, bus: Bus, run_id: str, build: Callable[[], Core], gate: Callable[[Core], StepGate],
          faults: Faults | None = None, owners: dict[str, str] | None = None) -> int:
    """Open the session, build the core with `build()`, serve; the exit code says how it ended. A core
    that cannot be built is reported as failed, with why, before the service exits."""
    from usvcosim.services.runtime.session import peer_config

    serving: list[ServiceAdapter] = []

    def _term(signum: int, frame: Any) -> None:
        if serving:  # never raise into the middle of a step or an MCAP record
            serving[0].terminate()
        else:
            raise SystemExit(143)

    signal.signal(signal.SIGTERM, _term)
    _die_with_parent()
    logging.basicConfig(level=logging.INFO, format=f"%(asctime)s {instance} %(levelname)s %(message)s")
    faults = faults or Faults()
    code = 0
    with zenoh.open(peer_config(bus.connect, bus.credentials, bus.listen, bus.peers)) as session:
        try:
            faults.check_build()
            core = faults.wrap_core(build())
        except Exception as exc:
            detail = f"{type(exc).__name__}: {exc}"
            log.error("%s failed to start: %s", instance, detail)
            _report_failed_start(session, run_id, instance, detail)
            return 1
        adapter = ServiceAdapter(session, core, run_id, gate(core), faults=faults, owners=owners)
        serving.append(adapter)
        state, detail = "stopped", ""
        try:
            adapter.run()
        except BaseException as exc:
            state, detail = "failed", f"{type(exc).__name__}: {exc}"
            code = exc.code if isinstance(exc, SystemExit) and isinstance(exc.code, int) else 1
            log.error("%s failed: %s", instance, detail)
        finally:
            adapter.quiesce()
            try:
                core.finish(adapter.stop_steps)
            except Exception as exc:
                state, detail, code = "failed", f"finish: {type(exc).__name__}: {exc}", 1
            adapter.close(state, detail)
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
