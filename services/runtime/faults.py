"""Fault injection for tests: wrappers a service opts into at start, never code in the hot path.

    USVCOSIM_FAULTS="plant@frigg:fail_at=300;controller@odin:lose_first"

* `fail_at=K`: the core raises in step K (a core that fails mid-run, on a Zenoh callback thread);
* `lose_first`: the first put of each of the service's data publishers never reaches the wire (the
  barrier's resend must recover it).

Read once, when a service starts (`from_environment`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from usvcosim.contracts.messages import CoreReport, Message
from usvcosim.services.core import Core, Need, Outputs

ENV = "USVCOSIM_FAULTS"


@dataclass(frozen=True)
class Faults:
    fail_at: int | None = None
    lose_first: bool = False

    def wrap_core(self, core: Core) -> Core:
        if self.fail_at is None:
            return core
        # the wrapper is of the wrapped core's kind (kind, stamp offset, observer are class attributes)
        cls = type(f"Failing{type(core).__name__}", (FailingCore,),
                   {"kind": core.kind, "stamp_offset": core.stamp_offset, "observer": core.observer})
        return cls(core, self.fail_at)

    def wrap_publisher(self, pub: Any) -> Any:
        return LoseFirstPut(pub) if self.lose_first else pub


def parse(spec: str, instance: str) -> Faults:
    """The faults `spec` (see the module docstring) gives `instance`."""
    fail_at, lose_first = None, False
    for item in filter(None, (s.strip() for s in spec.split(";"))):
        who, _, what = item.partition(":")
        if who != instance:
            continue
        name, _, value = what.partition("=")
        if name == "fail_at":
            fail_at = int(value)
        elif name == "lose_first":
            lose_first = True
        else:
            raise ValueError(f"{ENV}: unknown fault {name!r} (fail_at=K, lose_first)")
    return Faults(fail_at, lose_first)


def from_environment(instance: str) -> Faults:
    return parse(os.environ.get(ENV, ""), instance)


class FailingCore(Core):
    """A core that raises in step `at`; everything else is the wrapped core's."""

    def __init__(self, inner: Core, at: int):
        super().__init__(inner.instance, inner.run_id, inner.step_s)
        self.inner = inner
        self.at = at

    def subscriptions(self) -> list[str]:
        return self.inner.subscriptions()

    def publications(self) -> list[str]:
        return self.inner.publications()

    def needs(self, k: int) -> list[Need]:
        return self.inner.needs(k)

    def step(self, k: int, inputs: Mapping[str, Message | None]) -> Outputs:
        if k == self.at:
            raise RuntimeError(f"injected fault at step {k}")
        return self.inner.step(k, inputs)

    def observe(self, key: str, message: Message, payload: bytes) -> None:
        self.inner.observe(key, message, payload)

    def initial_outputs(self) -> Outputs:
        return self.inner.initial_outputs()

    def report(self) -> CoreReport:
        return self.inner.report()

    def finish(self, completed_steps: int | None = None) -> None:
        self.inner.finish(completed_steps)


class LoseFirstPut:
    """A publisher whose first put is lost on the wire."""

    def __init__(self, pub: Any):
        self.pub = pub
        self.lost = False

    def put(self, payload: bytes) -> None:
        if not self.lost:
            self.lost = True
            return
        self.pub.put(payload)

    def undeclare(self) -> None:
        self.pub.undeclare()
