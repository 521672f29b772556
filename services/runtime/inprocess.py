"""Every core in one process without Zenoh, through the same step gates as the distributed run
(services.runtime.gate) and in the step order of their kinds: the reference the distributed run
must equal byte for byte."""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

from usvcosim.contracts import topics
from usvcosim.contracts.messages import CoreReport, Message
from usvcosim.contracts.scenario import Scenario
from usvcosim.services.core import Core
from usvcosim.services.kinds import build_core, check_schedule, service_instances, sort_cores
from usvcosim.services.runtime.gate import gate_for


class InProcessRun:
    def __init__(self, scenario: Scenario, run_id: str, out_dir: str | Path):
        self.scenario = scenario
        self.run_id = run_id
        self.cores: list[Core] = []
        try:
            for inst in service_instances(scenario):
                self.cores.append(build_core(inst, scenario, run_id, out_dir))
        except Exception:
            self.finish()
            raise
        self.cores = sort_cores(self.cores)
        check_schedule(self.cores)
        self.gates = [gate_for(c, scenario) for c in self.cores]
        self._subs = [(g, c.subscriptions()) for g, c in zip(self.gates, self.cores, strict=True)]
        self._receivers: dict[str, list[Callable[[str, Message], None]]] = {}
        self.step_wall_ns: list[int] = []

    def _deliveries(self, key: str) -> list[Callable[[str, Message], None]]:
        """What a message on `key` is handed to, worked out once per key: each subscribing core's gate,
        then its `observe` where the core has one (no bus, no payload: an observer encodes what it needs)."""
        out: list[Callable[[str, Message], None]] = []
        for gate, subs in self._subs:
            if any(topics.matches(p, key) for p in subs):
                out.append(gate.put)
                if type(gate.core).observe is not Core.observe:
                    out.append(partial(gate.core.observe, payload=None))
        return out

    def _publish(self, key: str, msg: Message) -> None:
        receivers = self._receivers.get(key)
        if receivers is None:
            receivers = self._receivers[key] = self._deliveries(key)
        for deliver in receivers:
            deliver(key, msg)

    def run(self, steps: int, progress: Callable[[int], None] | None = None) -> int:
        for core in self.cores:
            for key, msg in core.initial_outputs():
                self._publish(key, msg)
        done = 0
        for k in range(steps):
            t0 = time.perf_counter_ns()
            for gate in self.gates:
                inputs = gate.lockstep_inputs(k)
                if inputs is None:  # check_schedule makes this impossible; say so if it ever is not
                    raise RuntimeError(f"{gate.core.instance}: inputs of step {k} missing in-process")
                for key, msg in gate.core.step(k, inputs):
                    self._publish(key, msg)
                gate.stepped(k)
            self.step_wall_ns.append(time.perf_counter_ns() - t0)
            done = k + 1
            if progress:
                progress(done)
        return done

    def reports(self) -> dict[str, CoreReport]:
        """Every core's report, with its links' samples."""
        out = {}
        for gate in self.gates:
            report = gate.core.report()
            if gate.links is not None:
                report = report.model_copy(update={"links": gate.links.samples()})
            out[gate.core.instance] = report
        return out

    def finish(self) -> None:
        for core in self.cores:
            core.finish()
