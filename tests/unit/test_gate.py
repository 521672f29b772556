"""The step gate's lockstep rule (services.runtime.gate): step k runs once every need is in the inbox,
whatever the arrival order, and a core polled on every arrival is asked for its needs once a step."""

from __future__ import annotations

import itertools
from collections.abc import Mapping

from usvcosim.contracts.messages import Header, Message, RunControl
from usvcosim.contracts.scenario import Scenario
from usvcosim.services.core import Core, Need, Outputs
from usvcosim.services.runtime.gate import StepGate

KEYS = ["a", "b", "c"]


class Counting(Core):
    """Reads a, b and c stamped k and b stamped k + 1 (a named need, as the recorder's); counts `needs`."""

    kind = "test"

    def __init__(self) -> None:
        super().__init__("test", "run", Scenario.model_validate({"vessels": [{"name": "v"}]}))
        self.asked: list[int] = []

    def subscriptions(self) -> list[str]:
        return KEYS

    def publications(self) -> list[str]:
        return []

    def needs(self, k: int) -> list[Need]:
        self.asked.append(k)
        return [Need(key, k) for key in KEYS] + [Need("b", k + 1, "b#next")]

    def step(self, k: int, inputs: Mapping[str, Message | None]) -> Outputs:
        return []


def message(step: int) -> Message:
    h = Header(run_id="run", source="x", seq=step, step=step, sim_time_s=step * 0.1, sent_ns=0)
    return RunControl(header=h, command="stop")


def test_every_arrival_order_runs_the_step_once_all_needs_are_in_and_asks_once() -> None:
    for order in itertools.permutations([("a", 0), ("b", 0), ("c", 0), ("b", 1)]):
        core = Counting()
        gate = StepGate(core)
        got = []
        for key, stamp in order:
            gate.put(key, message(stamp))
            got.append(gate.lockstep_inputs(0))
        assert all(g is None for g in got[:-1]), order
        inputs = got[-1]
        assert inputs is not None
        assert {slot: m.header.step for slot, m in inputs.items() if m} == {"a": 0, "b": 0, "c": 0, "b#next": 1}
        assert core.asked == [0]  # four polls, one question
        gate.stepped(0)
        for key, stamp in [("c", 1), ("b", 2)]:
            gate.put(key, message(stamp))
            assert gate.lockstep_inputs(1) is None  # a stamped 1 is missing
        gate.put("a", message(1))
        assert gate.lockstep_inputs(1) is not None
        assert core.asked == [0, 1]  # a new step is asked anew


def test_a_need_already_seen_is_not_checked_again_but_a_missing_one_always_is() -> None:
    core = Counting()
    gate = StepGate(core)
    gate.put("b", message(0))
    gate.put("b", message(1))
    gate.put("c", message(0))
    assert gate.lockstep_inputs(0) is None  # a stamped 0 is missing
    gate.put("a", message(5))  # the wrong stamp does not count
    assert gate.lockstep_inputs(0) is None
    gate.put("a", message(0))
    inputs = gate.lockstep_inputs(0)
    assert inputs is not None and inputs["a"] is not None and inputs["a"].header.step == 0
    assert core.asked == [0]
