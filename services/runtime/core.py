"""What every service core offers, and the step order shared by lockstep and --in-process.

A core is pure: `step(k, inputs) -> outputs`, messages in and messages out, no I/O, no Zenoh.
The Zenoh adapter (services.runtime.adapter) and the in-process executor (services.runtime.inprocess)
drive the same cores under the same semantics, defined here once:

* Messages are stamped with the step whose simulation time they describe (t_k = k * step_s).
* In step k every core reads, for each key in `needs(k)`, the message stamped with the given stamp.
  Cores produce messages stamped k, except the plant, which integrates over [t_k, t_k+1) and
  produces the state stamped k+1 (`STAMP_OFFSET`). Initial outputs (stamp 0, the plant's initial
  state) are published before step 0.
* Within a step, cores run in `STEP_ORDER`; a core may only need a same-step stamp from a kind
  earlier in that order (or from the plant's previous step). `check_schedule` enforces this, so
  lockstep can never deadlock and --in-process computes exactly what the distributed run computes.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from contracts.messages import Header, Message
from contracts.topics import parse

#: Kinds in the order they compute within one step (ticks are the clock's, above them all).
STEP_ORDER: tuple[str, ...] = ("traffic", "colav", "controller", "plant", "recorder")

#: Stamp of a kind's outputs in step k is k + offset.
STAMP_OFFSET: dict[str, int] = {"plant": 1}


@dataclass(frozen=True)
class Need:
    """At step k, read the message on `key` stamped `stamp` (None: realtime takes the latest)."""

    key: str
    stamp: int


@dataclass
class Counters:
    steps: int = 0
    errors: int = 0
    dropped_messages: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


class Core(ABC):
    """Base of every service core."""

    kind: str = ""
    #: False for pure observers (the recorder): they send no per-step `done` (see factory.OBSERVERS)
    in_barrier: bool = True

    def __init__(self, instance: str, run_id: str, step_s: float):
        self.instance = instance
        self.run_id = run_id
        self.step_s = step_s
        self.counters = Counters()
        self._seq: dict[str, int] = {}

    # --- the contract ------------------------------------------------------------------------------
    @abstractmethod
    def subscriptions(self) -> list[str]:
        """Key expressions this core listens to."""

    @abstractmethod
    def publications(self) -> list[str]:
        """Keys this core publishes on (declared once by the adapter)."""

    @abstractmethod
    def needs(self, k: int) -> list[Need]:
        """Which stamped messages step k reads (lockstep waits for all of them)."""

    @abstractmethod
    def step(self, k: int, inputs: Mapping[str, Message | None]) -> list[tuple[str, Message]]:
        """Compute step k from `inputs` (key -> message; None where nothing arrived yet in realtime)."""

    def observe(self, key: str, message: Message, payload: bytes) -> None:
        """Every message received on the subscriptions, as it arrives (the recorder logs them all)."""

    def initial_outputs(self) -> list[tuple[str, Message]]:
        """Outputs stamped 0 published before step 0 (the plant's initial state)."""
        return []

    def finish(self) -> None:
        """End of run: release resources (FMU instances, files)."""

    # --- helpers -----------------------------------------------------------------------------------
    def stamp(self, k: int) -> int:
        return k + STAMP_OFFSET.get(self.kind, 0)

    def header(self, key: str, stamp: int) -> Header:
        seq = self._seq.get(key, 0)
        self._seq[key] = seq + 1
        return Header(run_id=self.run_id, source=self.instance, seq=seq, step=stamp,
                      sim_time_s=round(stamp * self.step_s, 9), sent_ns=time.time_ns())


def check_schedule(cores: list[Core], steps_to_check: int = 2) -> None:
    """Raise ValueError if a same-step need could deadlock (see module docstring)."""
    producers: dict[str, Core] = {}
    for core in cores:
        for key in core.publications():
            producers[key] = core
    order = {kind: i for i, kind in enumerate(STEP_ORDER)}
    for core in cores:
        if core.kind not in order:
            raise ValueError(f"{core.instance}: kind {core.kind!r} is not in STEP_ORDER")
        for k in range(1, 1 + steps_to_check):
            for need in core.needs(k):
                src = producers.get(need.key)
                if src is None:
                    raise ValueError(f"{core.instance} needs {need.key}, which no service publishes")
                produced_in = need.stamp - STAMP_OFFSET.get(src.kind, 0)
                if produced_in > k or (produced_in == k and order[src.kind] >= order[core.kind]):
                    raise ValueError(f"{core.instance} needs {need.key} stamped {need.stamp} in step {k}, "
                                     f"but {src.instance} produces it in step {produced_in} "
                                     "at or after it in STEP_ORDER")


def sort_cores(cores: list[Core]) -> list[Core]:
    order = {kind: i for i, kind in enumerate(STEP_ORDER)}
    return sorted(cores, key=lambda c: order[c.kind])


def topic_of(key: str) -> str:
    return parse(key).topic
