"""Who a stalled lockstep barrier names (services.runtime.clocks): the one that does not answer a ping,
a silent observer before silent members. A frozen recorder's full queue blocks the members that publish
to it, so they miss the ping too; nothing a member does can silence an observer. With everyone
answering, a core that has not returned from its step (its ping says so) before the members waiting
for its outputs. No Zenoh: the clock runs against a supervisor that never hears a `done`."""

from __future__ import annotations

import pytest

from usvcosim.contracts.messages import StepInProgress
from usvcosim.contracts.scenario import Simulation
from usvcosim.services.runtime.clocks import LockstepClock
from usvcosim.services.runtime.supervisor import RunFailed

BARRIER = ["controller@frigg", "controller@odin", "plant@frigg", "plant@odin"]
EVERYONE = [*BARRIER, "recorder"]


class Silent:
    """A supervisor whose barrier never reports; `frozen` do not answer the ping, `stepping` answer that
    they are inside step k for s seconds."""

    def __init__(self, frozen: set[str], stepping: dict[str, tuple[int, float]] | None = None):
        self.frozen = frozen
        self.stepping = stepping or {}
        self.completed_steps = 0
        self.pinged: list[str] = []

    def next_done(self, timeout_s: float) -> None:
        return None

    def ping(self, names: list[str], timeout_s: float = 0.5) -> dict[str, StepInProgress | None]:
        self.pinged = list(names)
        return {n: StepInProgress(step=self.stepping[n][0], for_s=self.stepping[n][1]) if n in self.stepping else None
                for n in names if n not in self.frozen}

    def shared(self, name: str) -> str:
        return ""


def stall(frozen: set[str], stepping: dict[str, tuple[int, float]] | None = None, stall_s: float = 0.0) -> RunFailed:
    sim = Simulation(duration_s=10.0, step_s=0.1, barrier_timeout_s=0.01)
    clock = LockstepClock(lambda *args, **kwargs: None, Silent(frozen, stepping), sim, EVERYONE,  # type: ignore[arg-type]
                          BARRIER)
    with pytest.raises(RunFailed) as exc:
        clock._await(set(BARRIER), 50, 0, 99, 50, stall_s, {})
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


def test_a_core_that_does_not_return_from_its_step_is_named_not_those_waiting_for_it():
    failed = stall(set(), {"plant@odin": (50, 4.2)}, stall_s=0.5)
    assert failed.service == "plant@odin" and "its step 50 has not returned for 4.2 s" in failed.reason


def test_the_longest_in_its_step_is_named_and_a_silent_process_comes_first():
    assert stall(set(), {"plant@odin": (50, 1.0), "plant@frigg": (49, 3.0)}, stall_s=0.5).service == "plant@frigg"
    assert stall({"controller@odin"}, {"plant@frigg": (49, 3.0)}, stall_s=0.5).service == "controller@odin"


def test_a_step_shorter_than_the_stall_is_not_taken_for_a_stuck_one():
    failed = stall(set(), {"plant@odin": (50, 0.1)}, stall_s=0.5)
    assert failed.service == "controller@frigg" and "not returned" not in failed.reason
