"""Who a stalled lockstep barrier names (services.runtime.clocks): the one that does not answer a ping,
a silent observer before silent members. A frozen recorder's full queue blocks the members that publish
to it, so they miss the ping too; nothing a member does can silence an observer. No Zenoh: the clock
runs against a supervisor that never hears a `done`."""

from __future__ import annotations

import pytest

from usvcosim.contracts.scenario import Simulation
from usvcosim.services.runtime.clocks import LockstepClock
from usvcosim.services.runtime.supervisor import RunFailed

BARRIER = ["controller@frigg", "controller@odin", "plant@frigg", "plant@odin"]
EVERYONE = [*BARRIER, "recorder"]


class Silent:
    """A supervisor whose barrier never reports; `frozen` do not answer the ping."""

    def __init__(self, frozen: set[str]):
        self.frozen = frozen
        self.completed_steps = 0
        self.pinged: list[str] = []

    def next_done(self, timeout_s: float) -> None:
        return None

    def unresponsive(self, names: list[str], timeout_s: float = 0.5) -> list[str]:
        self.pinged = list(names)
        return [n for n in names if n in self.frozen]

    def shared(self, name: str) -> str:
        return ""


def stall(frozen: set[str]) -> RunFailed:
    sim = Simulation(duration_s=10.0, step_s=0.1, barrier_timeout_s=0.01)
    clock = LockstepClock(lambda *args, **kwargs: None, Silent(frozen), sim, EVERYONE, BARRIER)  # type: ignore[arg-type]
    with pytest.raises(RunFailed) as exc:
        clock._await(set(BARRIER), 50, 0, 99, 50, 0.0, {})
    return exc.value


def test_a_silent_observer_is_named_before_the_members_it_holds_up():
    failed = stall({"recorder", "controller@odin", "plant@frigg"})
    assert failed.service == "recorder" and "does not answer" in failed.reason


def test_a_frozen_member_is_named_when_the_observer_answers():
    failed = stall({"plant@odin"})
    assert failed.service == "plant@odin" and "does not answer" in failed.reason


def test_with_everyone_answering_the_first_member_waited_for_is_named():
    failed = stall(set())
    assert failed.service == "controller@frigg" and "does not answer" not in failed.reason
