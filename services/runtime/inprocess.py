"""Every core in one process without Zenoh, through the same step gates as the distributed run
(services.runtime.gate) and in the step order of their kinds: the reference the distributed run
must equal byte for byte.

With `observer_processes`, the observers (the recorder, the live view) run in processes of their own
(services.runtime.observer_process), as they do in a distributed run: the run encodes what it hands
them and steps on while they decode, format and write on the other core. Their files are the same
byte for byte."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from contextlib import suppress
from functools import partial
from pathlib import Path

from usvcosim.contracts import topics
from usvcosim.contracts.messages import CoreReport, Message
from usvcosim.contracts.scenario import Scenario
from usvcosim.services.core import Core
from usvcosim.services.kinds import build_core, check_schedule, kind_of, service_instances, sort_cores
from usvcosim.services.runtime.gate import gate_for, gate_report
from usvcosim.services.runtime.observer_process import ObserverProcess
from usvcosim.services.runtime.supervisor import RunFailed


class InProcessRun:
    def __init__(self, scenario: Scenario, run_id: str, out_dir: str | Path, observer_processes: bool = False,
                 tap: Callable[[str, Message], None] | None = None):
        """`tap(key, message)`: every message published, as it is (a Gymnasium environment's ground truth)."""
        self.scenario = scenario
        self.tap = tap
        self._confirming: list[Core] = []
        self.run_id = run_id
        self.out_dir = Path(out_dir)
        self.cores: list[Core] = []
        self.observers: list[ObserverProcess] = []  # started first: their interpreters start meanwhile
        self.step_wall_ns: list[int] = []
        try:
            instances = service_instances(scenario)
            for inst in instances:
                if observer_processes and kind_of(inst).observer:
                    try:
                        self.observers.append(ObserverProcess(inst, scenario, run_id, out_dir))
                    except OSError as exc:  # slower, not lost
                        print(f"usvcosim: warning: {inst} runs in the run's process: no process of its own "
                              f"could be started ({exc.strerror or exc})", file=sys.stderr)
            for inst in instances:
                if not any(o.instance == inst for o in self.observers):
                    try:
                        self.cores.append(build_core(inst, scenario, run_id, out_dir))
                    except Exception as exc:  # named, as a service process that cannot build its core is
                        raise RunFailed(inst, f"{type(exc).__name__}: {exc}") from exc
            self.cores = sort_cores(self.cores)
            check_schedule(self.cores)
            for observer in self.observers:
                observer.ready()
        except BaseException:
            with suppress(RunFailed):  # what went wrong first is what is raised
                self.finish()
            raise
        self.gates = [gate_for(c, scenario) for c in self.cores]
        by_core = {id(g.core): g for g in self.gates}

        def direct(core: Core, key: str) -> bool:
            links = by_core[id(core)].links
            return links is None or links.channel(key) is None

        for i, core in enumerate(self.cores):
            core.share(self.cores[:i], direct)
        self._subs = [(g, c.subscriptions()) for g, c in zip(self.gates, self.cores, strict=True)]
        self._receivers: dict[str, list[tuple[str, Callable[[str, Message], None]]]] = {}

    def _deliveries(self, key: str) -> list[tuple[str, Callable[[str, Message], None]]]:
        """What a message on `key` is handed to, worked out once per key: each subscribing core's gate,
        then its `observe` where the core has one (no bus, no payload: an observer encodes what it needs),
        each with the instance it belongs to (named when it raises)."""
        out: list[tuple[str, Callable[[str, Message], None]]] = []
        for gate, subs in self._subs:
            if any(topics.matches(p, key) for p in subs):
                out.append((gate.core.instance, gate.put))
                if type(gate.core).observe is not Core.observe:
                    out.append((gate.core.instance, partial(gate.core.observe, payload=None)))
        out += [(o.instance, o.put) for o in self.observers if any(topics.matches(p, key) for p in o.subscriptions)]
        return out

    def _publish(self, key: str, msg: Message) -> None:
        if self.tap is not None:
            self.tap(key, msg)
        receivers = self._receivers.get(key)
        if receivers is None:
            receivers = self._receivers[key] = self._deliveries(key)
        for instance, deliver in receivers:
            try:
                deliver(key, msg)
            except RunFailed:
                raise
            except Exception as exc:  # an observer's write (a full disk): the run stops with its name
                raise RunFailed(instance, f"{type(exc).__name__}: {exc}") from exc

    def start(self) -> None:
        """Before step 0: the initial outputs (the plant's initial states)."""
        for core in self.cores:
            for key, msg in core.initial_outputs():
                self._publish(key, msg)
        self._confirming = [g.core for g in self.gates if g.core.observer]  # rows written as the run goes

    def advance(self, k: int) -> None:
        """Step k of every core, in step order; the observers write what it completed."""
        t0 = time.perf_counter_ns()
        for gate in self.gates:
            inputs = gate.lockstep_inputs(k)
            if inputs is None:  # check_schedule and the gate make this impossible; say so if it ever is not
                raise RunFailed(gate.core.instance, f"inputs of step {k} missing in-process")
            try:
                outputs = gate.core.step(k, inputs)
            except Exception as exc:  # as a service process's would, the run stops with the core's name
                raise RunFailed(gate.core.instance, f"{type(exc).__name__}: {exc}") from exc
            for key, msg in outputs:
                self._publish(key, msg)
            gate.stepped(k)
        self.step_wall_ns.append(time.perf_counter_ns() - t0)
        for core in self._confirming:
            try:
                core.confirm(k)
            except Exception as exc:  # its rows' write (a full disk): the run stops with its name
                raise RunFailed(core.instance, f"{type(exc).__name__}: {exc}") from exc
        for o in self.observers:
            o.completed = k + 1

    def run(self, steps: int, progress: Callable[[int], None] | None = None) -> int:
        self.start()
        for k in range(steps):
            self.advance(k)
            if progress:
                progress(k + 1)
        return steps

    def reports(self) -> dict[str, CoreReport]:
        """Every core's report, with its links' samples; an observer process that never reported: the
        steps its files hold (its kind's `recorded`)."""
        out = {gate.core.instance: gate_report(gate) for gate in self.gates}
        for o in self.observers:
            report = o.report()
            if report is None:
                recorded = kind_of(o.instance).recorded
                report = CoreReport(steps=(recorded(self.out_dir) if recorded else None) or 0)
            out[o.instance] = report
        return out

    def finish(self) -> None:
        """Finish every core (each tried when another fails); the observer processes write the rows of
        the steps completed and close their files. RunFailed naming the first that failed."""
        failed: RunFailed | None = None
        try:
            for core in self.cores:
                try:
                    core.finish()
                except Exception as exc:  # a recorder closing its files on a full disk
                    failed = failed or RunFailed(core.instance, f"{type(exc).__name__}: {exc}")
        finally:  # a Ctrl-C meanwhile too: the observer processes still write their rows
            for o in self.observers:
                try:
                    o.finish(len(self.step_wall_ns))
                except RunFailed as exc:
                    failed = failed or exc
        if failed is not None:
            raise failed
