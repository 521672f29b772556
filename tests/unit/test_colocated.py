"""Services sharing a process (services.runtime.colocated): what comes from other processes is heard
once for the process, decoded once and handed to every member that subscribed to it, with the time
it arrived; what a member publishes never comes back over the bus; a sample that cannot be decoded is
refused in the name of every member it was for."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from usvcosim.contracts import topics
from usvcosim.contracts.messages import Header, Message, VesselState, encode
from usvcosim.contracts.scenario import Scenario
from usvcosim.services.core import Core, Need, Outputs
from usvcosim.services.runtime.colocated import Colocated

RUN = "run"


class Stub(Core):
    kind = "test"

    def __init__(self, instance: str, subs: list[str], pubs: list[str]):
        super().__init__(instance, RUN, Scenario.model_validate({"vessels": [{"name": "v"}]}))
        self._subs, self._pubs = subs, pubs

    def subscriptions(self) -> list[str]:
        return self._subs

    def publications(self) -> list[str]:
        return self._pubs

    def needs(self, k: int) -> list[Need]:
        return []

    def step(self, k: int, inputs: Mapping[str, Message | None]) -> Outputs:
        return []


class Member:
    def __init__(self, core: Core):
        self.core = core
        self.got: list[tuple[str, Message, int | None]] = []
        self.refused: list[str] = []

    def deliver(self, key: str, msg: Message, payload: bytes, arrived_ns: int | None = None) -> None:
        self.got.append((key, msg, arrived_ns))

    def malformed(self, key: str, detail: str) -> None:
        self.refused.append(key)

    def send_done(self, k: int, compute_ns: int, also: list[str] | None = None) -> None:
        pass


class Session:
    """Records what is subscribed; `publish` plays a sample from another process to the matching ones."""

    def __init__(self) -> None:
        self.subscribers: list[tuple[str, Callable[[Any], None]]] = []

    def declare_subscriber(self, pattern: str, callback: Callable[[Any], None]) -> Any:
        self.subscribers.append((pattern, callback))
        return type("Sub", (), {"undeclare": lambda self: None})()

    def publish(self, key: str, payload: bytes) -> None:
        payload_obj = type("Payload", (), {"to_bytes": lambda self: payload})()
        sample = type("Sample", (), {"key_expr": key, "payload": payload_obj})()
        for pattern, callback in self.subscribers:
            if topics.matches(pattern, key):
                callback(sample)


def state(vessel: str) -> bytes:
    h = Header(run_id=RUN, source=f"plant@{vessel}", seq=0, step=3, sim_time_s=0.3, sent_ns=1)
    return encode(VesselState(header=h, vessel=vessel, north_m=1.0, east_m=2.0, heading_rad=0.1, surge_mps=5.0,
                              sway_mps=0.0, yaw_rate_rps=0.0))


def group_of_frigg() -> tuple[Colocated, Session, list[Member]]:
    """frigg's process: its plant, and a controller and COLAV that both read odin's state."""
    odin, frigg = topics.state(RUN, "odin"), topics.state(RUN, "frigg")
    cores = [Stub("colav@frigg", [odin, frigg], []), Stub("controller@frigg", [odin, frigg], []),
             Stub("plant@frigg", [], [frigg])]
    group, session = Colocated(cores, RUN), Session()
    group.listen(session)  # type: ignore[arg-type]
    members = [Member(c) for c in cores]
    for m in members:
        group.join(m)
        group.subscribe(m, [p for p in m.core.subscriptions() if p not in group.local_keys])
    return group, session, members


def test_a_remote_message_is_heard_once_and_decoded_once_for_every_member_that_reads_it() -> None:
    _, session, (colav, controller, plant) = group_of_frigg()
    odin = topics.state(RUN, "odin")
    assert [p for p, _ in session.subscribers].count(odin) == 1  # one subscriber for the two readers
    session.publish(odin, state("odin"))
    assert [k for k, _, _ in colav.got] == [odin] and [k for k, _, _ in controller.got] == [odin]
    assert colav.got[0][1] is controller.got[0][1]  # one decoding, the same message object
    assert colav.got[0][2] is not None and colav.got[0][2] == controller.got[0][2]  # the arrival, stamped once
    assert plant.got == []


def test_what_a_member_publishes_is_not_taken_in_again_from_the_bus() -> None:
    group, session, members = group_of_frigg()
    wildcard = topics.all_pattern(RUN)
    group.subscribe(members[0], [wildcard])
    session.publish(topics.state(RUN, "frigg"), state("frigg"))  # the plant's own: delivered in memory
    assert all(m.got == [] for m in members)


def test_a_sample_that_does_not_decode_is_refused_by_each_member_it_was_for() -> None:
    _, session, (colav, controller, plant) = group_of_frigg()
    odin = topics.state(RUN, "odin")
    session.publish(odin, b'{"header": "not a header"}')
    assert colav.refused == [odin] and controller.refused == [odin] and plant.refused == []
    assert colav.got == [] and controller.got == []
