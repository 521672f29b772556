"""What every service core is: `step(k, inputs) -> outputs`, messages in and messages out, no I/O,
no Zenoh. The Zenoh adapter and the in-process executor drive the same cores through the same step
gate (usvcosim.services.runtime.gate), under the semantics defined here once:

* Messages are stamped with the step whose simulation time they describe (t_k = k * step_s).
* In step k a core reads, for each `Need(key, stamp)` of `needs(k)`, the message on that key with
  that stamp. Cores produce messages stamped k + `stamp_offset` (the plant integrates over
  [t_k, t_k+1) and produces the state stamped k+1). Initial outputs (stamp 0, the plant's initial
  state) are published before step 0.
* Within a step, cores run in the order of their kinds (usvcosim.services.kinds); a core may only
  need a same-step stamp from a kind earlier in that order (`kinds.check_schedule`).

A core's class says, once, what the bus must know of its kind: its `kind`, the `messages` it
publishes (the registry builds the message table from them), the keys it publishes on
(`keys_published`, known without building it: the router's access control; `publications()` is the
same list for a built instance), its `stamp_offset` and whether it is an `observer` (outside the
lockstep barrier after step 0: the recorder).
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from typing import ClassVar, NamedTuple, TypeVar

from usvcosim.contracts.messages import CoreReport, Header, Message
from usvcosim.contracts.scenario import Scenario
from usvcosim.contracts.topology import split_instance

Outputs = list[tuple[str, Message]]
M = TypeVar("M", bound=Message)


def all_of(inputs: Mapping[str, Message | None], keys: Sequence[str], cls: type[M]) -> list[M] | None:
    """The messages on `keys`, each of type `cls`, in that order; None while any is missing (realtime,
    before everything a step reads has arrived)."""
    out = []
    for key in keys:
        m = inputs.get(key)
        if not isinstance(m, cls):
            return None
        out.append(m)
    return out


class Need(NamedTuple):
    """At step k, read the message on `key` stamped `stamp`; it arrives in `inputs[name or key]` (a core
    that reads two stamps of one key names the second). A tuple: cores make several every step."""

    key: str
    stamp: int
    name: str | None = None

    @property
    def slot(self) -> str:
        return self.name or self.key


class Core(ABC):
    """Base of every service core."""

    kind: ClassVar[str] = ""
    #: The message types it publishes (their topics are the last segment of its keys).
    messages: ClassVar[tuple[type[Message], ...]] = ()
    #: Outputs of step k are stamped k + stamp_offset.
    stamp_offset: ClassVar[int] = 0
    #: An observer sends no per-step `done` after step 0: the plant/controller loop never waits for it
    #: (step 0 waits for it once, which proves every route to it exists; the runner waits for it at the end).
    observer: ClassVar[bool] = False

    def __init__(self, instance: str, run_id: str, scenario: Scenario):
        self.instance = instance
        self.vessel = split_instance(instance)[1]
        self.run_id = run_id
        self.scenario = scenario
        self.step_s = scenario.simulation.step_s
        self.steps = 0
        self._seq: dict[str, int] = {}
        self._published: list[str] | None = None

    # --- the contract ------------------------------------------------------------------------------
    @abstractmethod
    def subscriptions(self) -> list[str]:
        """Key expressions this core listens to."""

    @classmethod
    def keys_published(cls, scenario: Scenario, run_id: str, vessel: str | None) -> list[str]:
        """The keys an instance of this kind publishes on, known without building it (the router's access
        control gives each participant exactly these, whoever runs the instance): the one declaration."""
        return []

    def publications(self) -> list[str]:
        """Keys this core publishes on (declared once by the adapter): `keys_published` of its instance."""
        if self._published is None:
            self._published = self.keys_published(self.scenario, self.run_id, self.vessel)
        return list(self._published)

    @abstractmethod
    def needs(self, k: int) -> list[Need]:
        """Which stamped messages step k reads (lockstep waits for all of them): a function of k, asked
        once per step (the gate keeps the answer while it waits)."""

    @abstractmethod
    def step(self, k: int, inputs: Mapping[str, Message | None]) -> Outputs:
        """Compute step k from `inputs` (key -> message; None where nothing arrived yet in realtime)."""

    def observe(self, key: str, message: Message, payload: bytes | None) -> None:  # noqa: B027 (optional hook)
        """Every message received on the subscriptions, as it arrives (the recorder logs them all)."""

    def confirm(self, through: int) -> None:  # noqa: B027 (optional hook)
        """The run completed every step up to `through` (a lockstep tick, an in-process run's progress):
        an observer may write what it holds of them (the recorder's rows)."""

    def share(self, earlier: Sequence[Core], direct: Callable[[Core, str], bool]) -> None:  # noqa: B027 (optional hook)
        """Before step 0 of an in-process run: the cores that step before this one in the same step, and
        `direct(core, key)`, whether that core is handed the messages on `key` as they were published (no
        link between): with them a core may do once what two would compute alike from the same messages
        (the per-vessel controllers' formation guidance)."""

    def initial_outputs(self) -> Outputs:
        """Outputs stamped 0 published before step 0 (the plant's initial state)."""
        return []

    def report(self) -> CoreReport:
        """What this core hands to the run summary (override to add to it, e.g. COLAV's encounters)."""
        return CoreReport(steps=self.steps)

    def finish(self, completed_steps: int | None = None) -> None:  # noqa: B027 (optional hook)
        """End of run: release resources (FMU instances, files). `completed_steps`: the steps the whole
        run completed (the runner's stop), None where that is not known."""

    # --- helpers -----------------------------------------------------------------------------------
    def stamp(self, k: int) -> int:
        return k + self.stamp_offset

    def header(self, key: str, stamp: int) -> Header:
        seq = self._seq.get(key, 0)
        self._seq[key] = seq + 1
        return Header(run_id=self.run_id, source=self.instance, seq=seq, step=stamp,
                      sim_time_s=round(stamp * self.step_s, 9), sent_ns=time.time_ns())
