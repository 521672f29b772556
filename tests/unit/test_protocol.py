"""The service protocol (services.runtime.protocol) driven without Zenoh: a real plant core, ticks and
commands handed to it as the adapter would after decoding, and every put its transport makes written
down. Lockstep steps as soon as inputs and the horizon allow, `done` and telemetry on the report
steps, a resend tick puts again what was produced from the step before on, the stop, what is refused."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from usvcosim.contracts import topics
from usvcosim.contracts.messages import ActuatorCommand, ClockTick, Header, Message, RunControl
from usvcosim.contracts.scenario_file import load_scenario
from usvcosim.services.kinds import build_core, decode, owners
from usvcosim.services.runtime.gate import gate_for
from usvcosim.services.runtime.protocol import ServiceFailed, ServiceProtocol

ROOT = Path(__file__).resolve().parents[2]
RUN = "r"


class Bus:
    """The transport: every put, in order."""

    def __init__(self) -> None:
        self.puts: list[tuple[str, bytes]] = []

    def put(self, key: str, payload: bytes) -> None:
        self.puts.append((key, payload))

    def on(self, key: str) -> list[Message]:
        return [decode(topics.topic_of(k), p) for k, p in self.puts if k == key]

    def clear(self) -> None:
        self.puts.clear()


@pytest.fixture
def plant(tmp_path):
    sc = load_scenario(ROOT / "scenarios" / "autopilot-step.toml", ["simulation.duration_s=1.0"])  # 10 steps
    core = build_core("plant@odin", sc, RUN, tmp_path)
    bus = Bus()
    protocol = ServiceProtocol(core, RUN, gate_for(core, sc), bus.put, owners=owners(sc, RUN))
    yield protocol, bus
    core.finish()


def header(source: str, step: int, seq: int, run: str = RUN) -> Header:
    return Header(run_id=run, source=source, seq=seq, step=step, sim_time_s=step * 0.1, sent_ns=0)


def tick(step: int, horizon: int, resend: bool = False, seq: int | None = None) -> ClockTick:
    return ClockTick(header=header("clock", step, step if seq is None else seq), mode="lockstep", final_step=9,
                     horizon=horizon, report_every=5, resend=resend)


def command(k: int, source: str = "controller@odin", run: str = RUN) -> ActuatorCommand:
    return ActuatorCommand(header=header(source, k, k, run), vessel="odin", throttle=0.5, nozzle=0.5)


def admit(p: ServiceProtocol, key: str, msg: Message) -> None:
    p.admit(key, msg, None, 0, observed=False)
    p.advance()


STATE = topics.state(RUN, "odin")
COMMAND = topics.command(RUN, "odin")
DONE = topics.done(RUN, "plant@odin")
TELEMETRY = topics.telemetry(RUN, "plant@odin")
TICK = topics.tick(RUN)


def test_lockstep_steps_as_inputs_and_the_horizon_allow_with_done_on_report_steps(plant):
    p, bus = plant
    admit(p, COMMAND, command(0))  # before any tick: held in the gate, nothing runs
    assert bus.puts == []
    admit(p, TICK, tick(0, horizon=3))
    # the initial state (stamp 0), then step 0 (state stamped 1) with its done and telemetry (a report step)
    assert [k for k, _ in bus.puts] == [STATE, STATE, DONE, TELEMETRY]
    assert [m.header.step for m in bus.on(STATE)] == [0, 1]
    for k in (1, 2, 3, 4):
        admit(p, COMMAND, command(k))
    # steps 1-3 ran as their commands came; step 4 waits for the horizon
    assert [m.header.step for m in bus.on(STATE)] == [0, 1, 2, 3, 4]
    assert p.gate.next_step == 4 and [m.header.step for m in bus.on(DONE)] == [0]
    admit(p, TICK, tick(3, horizon=9))  # step 4 runs on the command it has; 5 waits for its own
    assert [m.header.step for m in bus.on(STATE)][-1] == 5 and [m.header.step for m in bus.on(DONE)] == [0]
    for k in range(5, 10):
        admit(p, COMMAND, command(k))
    assert [m.header.step for m in bus.on(DONE)] == [0, 5, 9]  # every 5th step (report_every) and the final
    assert p.gate.next_step == 10 and p.core.steps == 10


def test_a_resend_tick_puts_again_what_it_produced_from_the_step_before_on(plant):
    p, bus = plant
    admit(p, TICK, tick(0, horizon=9))
    for k in range(4):
        admit(p, COMMAND, command(k))
    sent = list(bus.puts)
    bus.clear()
    admit(p, TICK, tick(2, horizon=9, resend=True, seq=100))
    # the initial state and everything of steps 1 on (states stamped 2-4), byte for byte, in the order first
    # sent; step 0's state, done and telemetry are no longer kept (the clock has confirmed step 0)
    assert bus.puts == [(k, b) for k, b in sent if k == STATE and json.loads(b)["header"]["step"] in (0, 2, 3, 4)]
    assert p.resends == 1


def test_the_stop_and_what_is_refused(plant):
    p, bus = plant
    admit(p, TICK, tick(0, horizon=9))
    admit(p, COMMAND, command(0, source="controller@frigg"))  # not the key's owner
    admit(p, COMMAND, command(0, run="other"))  # another run
    assert p.admission.refused == {"wrong_source": 1, "foreign_run": 1} and p.gate.next_step == 0
    for k in range(4):
        admit(p, COMMAND, command(k))
    admit(p, COMMAND, command(3))  # again, for the step in progress: a barrier resend's duplicate, passed
    admit(p, TICK, tick(3, horizon=9))  # the clock confirmed step 3
    admit(p, COMMAND, command(0))  # received before and stamped older than the step before: a replay
    assert p.admission.refused == {"wrong_source": 1, "foreign_run": 1, "replayed": 1} and p.gate.next_step == 4
    observers_only = RunControl(header=header("runner", 0, 0), command="stop", scope="observers", completed_steps=4)
    admit(p, topics.control(RUN), observers_only)
    assert not p.stopped  # a barrier member outlasts the observers' stop
    stop = RunControl(header=header("runner", 0, 1), command="stop", reason="end of run", completed_steps=4)
    admit(p, topics.control(RUN), stop)
    assert p.stopped and p.stop_steps == 4 and p.stop_reason == "end of run"
    admit(p, COMMAND, command(4))
    assert p.gate.next_step == 4  # stopped: no more steps
    report = json.loads(p.status("stopped"))
    assert report["state"] == "stopped" and report["report"]["steps"] == 4 and report["report"]["dropped_messages"] == 3


def test_a_core_that_publishes_on_a_key_it_did_not_declare_fails(plant):
    p, _ = plant
    p._published = frozenset()  # as if its kind declared nothing
    with pytest.raises(ServiceFailed, match="undeclared key"):
        admit(p, TICK, tick(0, horizon=9))
