"""A run on hosts of their own (`usvcosim run --netns`) with its links cut while it runs, for the tests
of what a radio out of range does: start the run, wait until it steps, act on one host (its link cut,
restored; its router killed), and wait for the run to end."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from usvcosim.services.runtime import netns
from usvcosim.services.runtime.netns import Topology

ROOT = Path(__file__).resolve().parents[1]


def no_namespaces() -> str | None:
    """Why this machine cannot make network namespaces (not root, no iproute2), None where it can."""
    from usvcosim.contracts.errors import InputError

    try:
        netns.check()
    except InputError as exc:
        return str(exc)
    return None


def start(out: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "usvcosim", "run", "--netns", "--out", str(out), "--quiet",
                             "--no-plots", *args], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def topology_of(out: Path, timeout_s: float = 90.0, rows: int = 300) -> Topology:
    """The run's hosts, from its run.json, once its timeseries has `rows` rows (it steps)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            doc = json.loads((out / "run.json").read_text())
            csv = (out / "timeseries.csv").read_bytes()
        except (OSError, json.JSONDecodeError):
            time.sleep(0.1)
            continue
        if "hosts" in doc and csv.count(b"\n") > rows:
            t = Topology.plan(doc["run_id"], [h for h in doc["hosts"] if h != netns.SHORE])
            assert {n: h.namespace for n, h in t.hosts.items()} == {
                n: h["namespace"] for n, h in doc["hosts"].items()}, doc["hosts"]
            return t
        time.sleep(0.1)
    raise AssertionError(f"the run in {out} did not step within {timeout_s} s")


def during(out: Path, act: Callable[[Topology], None], *args: str, timeout_s: float = 240.0
           ) -> tuple[subprocess.CompletedProcess, float]:
    """The run started, `act(topology)` done once it steps; its result and the seconds from the end of
    `act` to the run's end."""
    proc = start(out, *args)
    try:
        act(topology_of(out))
        acted = time.monotonic()
        stdout, stderr = proc.communicate(timeout=timeout_s)
        return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr), time.monotonic() - acted
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def cut_for(host: str, seconds: float) -> Callable[[Topology], None]:
    def act(t: Topology) -> None:
        netns.set_link(t, host, up=False)
        time.sleep(seconds)
        netns.set_link(t, host, up=True)
    return act


def cut(host: str) -> Callable[[Topology], None]:
    return lambda t: netns.set_link(t, host, up=False)


def kill_router(out: Path, host: str) -> Callable[[Topology], None]:
    """The router of `host` killed (SIGKILL: its computer lost power), by the pid its run.json gives."""
    def act(t: Topology) -> None:
        pid = json.loads((out / "run.json").read_text())["hosts"][host]["router_pid"]
        os.kill(pid, signal.SIGKILL)
    return act
