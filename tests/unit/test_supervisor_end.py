"""How the runner decides a run that finished its steps is complete: every observer wrote every step, and
every member it started said how it ended - its final status is its part of summary.json (links,
encounters, steps). Over a congested link (a vessel's radio, tests/system/test_netns.py) that status comes
seconds after its process exited: it is waited for, and a run whose member never said it is not complete."""

from __future__ import annotations

import threading
import time

from usvcosim.contracts import topics
from usvcosim.contracts.messages import CoreReport, Header, ServiceStatus, encode
from usvcosim.services.runtime.supervisor import Supervisor

RUN = "end-test"


class _Nothing:
    def put(self, payload: bytes) -> None:
        pass

    def undeclare(self) -> None:
        pass


class _Session:
    """What the supervisor asks of a Zenoh session, without one: its subscriptions and its control publisher."""

    def liveliness(self) -> _Session:
        return self

    def declare_subscriber(self, *args, **kwargs) -> _Nothing:
        return _Nothing()

    def declare_publisher(self, *args, **kwargs) -> _Nothing:
        return _Nothing()


class _Proc:
    def __init__(self, instances: tuple[str, ...], code: int | None):
        self.instances, self.code = instances, code

    def exited(self) -> int | None:
        return self.code


def _supervisor(started: dict[str, int | None]) -> Supervisor:
    sup = Supervisor(_Session(), RUN, ["plant@odin", "controller@odin", "recorder", "colav"], 0.1)
    for name, code in started.items():
        sup.started(_Proc((name,), code))  # type: ignore[arg-type]
    sup.completed_steps = sup.final_steps = 10
    sup.alive = set(sup.instances)
    return sup


def _status(name: str, state: str, steps: int = 10, detail: str = "") -> ServiceStatus:
    h = Header(run_id=RUN, source=name, seq=1, step=steps, sim_time_s=1.0, sent_ns=time.time_ns())
    return ServiceStatus(header=h, service=name, pid=1, state=state, detail=detail,  # type: ignore[arg-type]
                         report=CoreReport(steps=steps))


def test_a_run_is_complete_when_every_started_member_and_observer_said_it_stopped():
    sup = _supervisor({"plant@odin": 0, "controller@odin": 0, "recorder": 0})  # colav: external
    for name in ("plant@odin", "controller@odin", "recorder"):
        sup.statuses[name] = _status(name, "stopped")
    assert sup.incomplete(["recorder"]) is None


def test_a_member_whose_final_status_never_came_is_named():
    sup = _supervisor({"plant@odin": 0, "controller@odin": 0, "recorder": 0})
    sup.statuses["recorder"] = _status("recorder", "stopped")
    sup.statuses["plant@odin"] = _status("plant@odin", "stopped")
    sup.statuses["controller@odin"] = _status("controller@odin", "ready", steps=0)  # its last word: at the start
    failure = sup.incomplete(["recorder"])
    assert failure is not None and failure.service == "controller@odin"
    assert failure.reason.startswith("never reported how it ended after the last step"), failure.reason
    sup.statuses["controller@odin"] = _status("controller@odin", "failed", detail="SystemExit: 143")
    failure = sup.incomplete(["recorder"])
    assert failure is not None and failure.reason.startswith("SystemExit: 143"), failure.reason


def test_the_stop_waits_for_the_status_of_a_process_that_ended_well_but_not_for_one_that_died():
    sup = _supervisor({"plant@odin": 0, "controller@odin": 0, "recorder": 0})
    sup.instances = ["plant@odin"]

    def late() -> None:  # the final status, a second behind its process's exit (a congested radio)
        time.sleep(1.0)
        sup.events.put(("status", topics.status(RUN, "plant@odin"), encode(_status("plant@odin", "stopped"))))

    t = threading.Thread(target=late)
    t.start()
    sup.stop("end of run", grace_s=10.0, progress_timeout_s=5.0)
    t.join()
    assert sup.statuses["plant@odin"].state == "stopped"  # heard, though its process had exited
    died = _supervisor({"plant@odin": -9})
    died.instances = ["plant@odin"]
    t0 = time.monotonic()
    died.stop("end of run", grace_s=10.0, progress_timeout_s=5.0)
    assert time.monotonic() - t0 < 2.0 and "plant@odin" not in died.statuses  # nothing more to wait for
