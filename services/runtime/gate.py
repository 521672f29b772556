"""The step gate: the one rule for when a core may compute step k and with which inputs, shared by
the Zenoh adapter and the in-process executor (so the two cannot drift).

Lockstep: step k runs once every `Need(key, stamp)` of `core.needs(k)` is in the inbox (by stamp,
whatever the arrival order; through the links, the stamp delivered by step k) and k <= the clock's
horizon. Realtime: step k runs on tick k with the latest message per key. The inbox keeps one
message per (key, stamp), by stamp, and forgets stamps older than the history window (stamp 0, known
to all at t = 0, stays).
"""

from __future__ import annotations

from usvcosim.contracts.messages import CoreReport, Message
from usvcosim.contracts.scenario import Scenario
from usvcosim.services.core import Core, Need
from usvcosim.services.runtime.links import LinkPolicy, history_window

Inputs = dict[str, Message | None]
PURGE_EVERY = 16  # steps between forgetting the stamps older than the window


class StepGate:
    def __init__(self, core: Core, links: LinkPolicy | None = None, window: int = 1):
        self.core = core
        self.links = links
        self.window = window
        self.inbox: dict[int, dict[str, Message]] = {}  # stamp -> key -> message (forgotten by stamp)
        self.latest: dict[str, Message] = {}
        self.next_step = 0
        # the step being waited for: its needs resolved once (through the links) to (need, slot, stamp
        # used) and how many of them are known to be in the inbox (nothing leaves it before the step
        # runs): a core polled on every arrival (the recorder takes in ~10 messages a step) asks and
        # checks each need once, not each time
        self._waiting: tuple[int, list[tuple[Need, str, int]]] | None = None
        self._present = 0
        # through a link, the stamp each key's need used last: kept past the window, since a lossy link
        # falls back to it for as many steps as it goes on losing (ten losses in a row outlived a
        # window of five steps, and the next step's input was gone: "inputs of step 17 missing")
        self._used: dict[str, int] = {}

    def put(self, key: str, msg: Message) -> None:
        """A message has arrived (lockstep: every message; realtime: once its link delay has passed)."""
        stamp = msg.header.step
        at = self.inbox.get(stamp)
        if at is None:
            at = self.inbox[stamp] = {}
        at[key] = msg
        self.latest[key] = msg

    def lockstep_inputs(self, k: int) -> Inputs | None:
        """The inputs of step k, or None while one is missing. Link telemetry counts the step (once, when
        it can run)."""
        waiting = self._waiting
        if waiting is None or waiting[0] != k:
            links = self.links
            needs = self.core.needs(k)
            waiting = self._waiting = (k, [(n, n.slot, n.stamp if links is None else links.stamp(n.key, n.stamp))
                                           for n in needs])
            self._present = 0
        resolved = waiting[1]
        inbox = self.inbox
        for i in range(self._present, len(resolved)):
            n, _, used = resolved[i]
            at = inbox.get(used)
            if at is None or n.key not in at:
                self._present = i
                return None
        self._present = len(resolved)
        if self.links is not None:
            for n, _, used in resolved:
                self.links.record(n.key, n.stamp, used)
                self._used[n.key] = used
        return {slot: inbox[used][n.key] for n, slot, used in resolved}

    def realtime_inputs(self, k: int) -> Inputs:
        """The latest message per needed key (None where nothing has arrived yet); a second stamp of a
        key (a named need) has no latest of its own."""
        return {n.slot: self.latest.get(n.key) if n.name is None else None for n in self.core.needs(k)}

    def stepped(self, k: int) -> None:
        """Step k is done: the next one is k + 1, and history older than the window is forgotten."""
        self.next_step = k + 1
        self._waiting = None
        oldest = k - self.window
        if oldest > 1 and k % PURGE_EVERY == 0:  # a stamp kept a few steps longer is never read
            used = self._used
            inbox = self.inbox
            for stamp in [s for s in inbox if 0 < s < oldest]:
                at = inbox.pop(stamp)
                if used:  # what a lossy link still delivers
                    kept = {key: m for key, m in at.items() if used.get(key) == stamp}
                    if kept:
                        inbox[stamp] = kept


def gate_for(core: Core, scenario: Scenario) -> StepGate:
    """A core's step gate with its links: the same in every process of a run and in-process."""
    links = LinkPolicy(scenario, core.instance) if scenario.links else None
    return StepGate(core, links, history_window(scenario))


def gate_report(gate: StepGate) -> CoreReport:
    """A core's report with its links' samples (what the summary reads), wherever the core ran."""
    report = gate.core.report()
    if gate.links is not None:
        report = report.model_copy(update={"links": gate.links.samples()})
    return report
