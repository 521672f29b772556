"""Run every core in one process without Zenoh, under the lockstep semantics of
services.runtime.core (same needs, same STEP_ORDER): the reference the distributed run must equal."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from contracts import topics
from contracts.messages import Message, encode
from contracts.scenario import Scenario
from services.runtime.core import Core, check_schedule, sort_cores
from services.runtime.factory import build_core, service_instances
from services.runtime.links import LinkPolicy, history_window


class InProcessRun:
    def __init__(self, scenario: Scenario, run_id: str, out_dir: str | Path, fmu_path: str | None = None):
        self.scenario = scenario
        self.run_id = run_id
        self.cores: list[Core] = []
        try:
            for inst in service_instances(scenario):
                self.cores.append(build_core(inst, scenario, run_id, out_dir, fmu_path))
        except Exception:
            self.finish()
            raise
        self.cores = sort_cores(self.cores)
        check_schedule(self.cores)
        self._subs = [(c, c.subscriptions()) for c in self.cores]
        self._observers: dict[str, list[Core]] = {}
        self._store: dict[tuple[str, int], Message] = {}
        self.step_wall_ns: list[int] = []
        self._links = {c.instance: LinkPolicy(scenario, c.instance) for c in self.cores} if scenario.links else {}
        self._window = history_window(scenario)

    def _publish(self, key: str, msg: Message) -> None:
        self._store[(key, msg.header.step)] = msg
        observers = self._observers.get(key)
        if observers is None:  # which cores subscribe to a key is worked out once per key
            observers = self._observers[key] = [c for c, subs in self._subs
                                                 if any(topics.matches(p, key) for p in subs)]
        if observers:
            payload = encode(msg)
            for core in observers:
                core.observe(key, msg, payload)

    def run(self, steps: int, progress: Callable[[int], None] | None = None) -> int:
        for core in self.cores:
            for key, msg in core.initial_outputs():
                self._publish(key, msg)
        done = 0
        for k in range(steps):
            t0 = time.perf_counter_ns()
            for core in self.cores:
                policy = self._links.get(core.instance)
                if policy is None:
                    inputs = {n.key: self._store[(n.key, n.stamp)] for n in core.needs(k)}
                else:
                    inputs = {}
                    for n in core.needs(k):
                        used = policy.stamp(n.key, n.stamp)
                        inputs[n.key] = self._store[(n.key, used)]
                        policy.record(n.key, n.stamp, used)
                for key, msg in core.step(k, inputs):
                    self._publish(key, msg)
            # history: needs reach back one step, or as far as the links delay (and stamp 0 stays)
            for key_stamp in [ks for ks in self._store if 0 < ks[1] < k - self._window]:
                del self._store[key_stamp]
            self.step_wall_ns.append(time.perf_counter_ns() - t0)
            done = k + 1
            if progress:
                progress(done)
        return done

    def finish(self) -> None:
        for core in self.cores:
            if core.instance in self._links:
                core.counters.extra["links"] = self._links[core.instance].stats()
            core.finish()
