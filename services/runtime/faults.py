"""Fault injection for tests: wrappers a service opts into at start, never code in the hot path.

    USVCOSIM_FAULTS="plant@frigg:fail_at=300;controller@odin:lose_first"

* `fail_at=K`: the core raises in step K (a core that fails mid-run, on a Zenoh callback thread);
* `exit_at=K`: the service's process exits (code 70) in step K, as a killed one does;
* `fail_build`: building the core fails (a service that cannot start);
* `lose_first`: the first put of each of the service's data publishers never reaches the wire (the
  barrier's resend must recover it);
* `slow_ms=N`: every step takes N ms longer (a slow service); with `slow_at=K` only step K does;
* `disk_full_after=N`: the recorder's files refuse to grow after N rows (ENOSPC), as a full disk does.

Read once, when a service starts (`from_environment`).
"""

from __future__ import annotations

import errno
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from usvcosim.contracts.messages import CoreReport, Message
from usvcosim.services.core import Core, Need, Outputs

ENV = "USVCOSIM_FAULTS"


@dataclass(frozen=True)
class Faults:
    fail_at: int | None = None
    exit_at: int | None = None
    fail_build: bool = False
    lose_first: bool = False
    slow_ms: float = 0.0
    slow_at: int | None = None
    disk_full_after: int | None = None

    def check_build(self) -> None:
        if self.fail_build:
            raise RuntimeError("injected fault: the core cannot be built")

    def wrap_core(self, core: Core) -> Core:
        if self.disk_full_after is not None and hasattr(core, "sink"):
            core.sink = DiskFullSink(core.sink, self.disk_full_after)
        if self.fail_at is None and self.exit_at is None and not self.slow_ms:
            return core
        # the wrapper is of the wrapped core's kind (kind, stamp offset, observer are class attributes)
        cls = type(f"Faulty{type(core).__name__}", (FailingCore,),
                   {"kind": core.kind, "stamp_offset": core.stamp_offset, "observer": core.observer})
        return cls(core, self.fail_at, self.slow_ms, self.slow_at, self.exit_at)

    def wrap_publisher(self, pub: Any) -> Any:
        return LoseFirstPut(pub) if self.lose_first else pub


def parse(spec: str, instance: str) -> Faults:
    """The faults `spec` (see the module docstring) gives `instance`."""
    found: dict[str, Any] = {}
    for item in filter(None, (s.strip() for s in spec.split(";"))):
        who, _, what = item.partition(":")
        if who != instance:
            continue
        name, _, value = what.partition("=")
        if name in ("fail_at", "exit_at", "disk_full_after", "slow_at"):
            found[name] = int(value)
        elif name == "slow_ms":
            found[name] = float(value)
        elif name in ("lose_first", "fail_build"):
            found[name] = True
        else:
            raise ValueError(f"{ENV}: unknown fault {name!r} (fail_at=K, exit_at=K, fail_build, lose_first, "
                             "slow_ms=N, slow_at=K, disk_full_after=N)")
    return Faults(**found)


def from_environment(instance: str) -> Faults:
    return parse(os.environ.get(ENV, ""), instance)


class FailingCore(Core):
    """A core that raises in step `at` (or is `slow_ms` slower every step, or in step `slow_at` only; or
    ends its process in step `exit_at`); everything else is the wrapped core's."""

    def __init__(self, inner: Core, at: int | None, slow_ms: float = 0.0, slow_at: int | None = None,
                 exit_at: int | None = None):
        super().__init__(inner.instance, inner.run_id, inner.scenario)
        self.inner = inner
        self.at = at
        self.slow_s = slow_ms / 1000.0
        self.slow_at = slow_at
        self.exit_at = exit_at

    def subscriptions(self) -> list[str]:
        return self.inner.subscriptions()

    def publications(self) -> list[str]:
        return self.inner.publications()

    def needs(self, k: int) -> list[Need]:
        return self.inner.needs(k)

    def step(self, k: int, inputs: Mapping[str, Message | None]) -> Outputs:
        if k == self.at:
            raise RuntimeError(f"injected fault at step {k}")
        if k == self.exit_at:
            os._exit(70)
        if self.slow_s and (self.slow_at is None or k == self.slow_at):
            time.sleep(self.slow_s)
        out = self.inner.step(k, inputs)
        self.steps = self.inner.steps
        return out

    def observe(self, key: str, message: Message, payload: bytes | None) -> None:
        self.inner.observe(key, message, payload)

    def initial_outputs(self) -> Outputs:
        return self.inner.initial_outputs()

    def report(self) -> CoreReport:
        return self.inner.report()

    def confirm(self, through: int) -> None:
        self.inner.confirm(through)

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


class DiskFullSink:
    """A recorder's sink that, after `rows` rows, fails every write as a full disk does (ENOSPC)."""

    def __init__(self, sink: Any, rows: int):
        self.sink = sink
        self.left = rows

    def row(self, text: str) -> None:
        if self.left <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.left -= 1
        self.sink.row(text)

    def message(self, key: str, message: Message, payload: bytes | None) -> None:
        if self.left <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.sink.message(key, message, payload)

    def scene(self, update: Any, sim_time_s: float) -> None:
        if self.left <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.sink.scene(update, sim_time_s)

    def close(self) -> None:
        self.sink.close()
