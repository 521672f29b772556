"""Finding a run's service processes by their command line (`usvcosim service NAME --run=ID ...`), for
the tests that signal, freeze or count them; running a check in a spawned process of its own."""

from __future__ import annotations

import json
import multiprocessing as mp
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any


def service_pids(run_id: str, instance: str | None = None) -> list[int]:
    """The processes of the run's services (of one instance only, if given)."""
    pids = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            words = (proc / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if (b"service" in words and f"--run={run_id}".encode() in words
                and (instance is None or instance.encode() in words)):
            pids.append(int(proc.name))
    return pids


def pid_of(out: Path, instance: str, timeout_s: float = 60.0) -> int:
    """The pid of a service of the run writing into `out`, once it has started."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if (out / "run.json").exists():
            run_id = json.loads((out / "run.json").read_text() or "{}").get("run_id")
            if run_id and (pids := service_pids(run_id, instance)):
                return pids[0]
        time.sleep(0.05)
    raise AssertionError(f"{instance} did not start")


def in_spawned(target: Callable[[Any], None], timeout_s: float = 60.0) -> Any:
    """What `target(queue)` puts on its queue, run in a spawned process (Zenoh sessions, scheduling
    changes: kept out of the test process); the process is joined whatever happens."""
    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    p = ctx.Process(target=target, args=(out,))
    p.start()
    try:
        return out.get(timeout=timeout_s)
    finally:
        p.join(30)
