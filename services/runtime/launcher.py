"""Start service processes and make sure none is left behind.

Each service is a fresh interpreter (`python -m usvcosim service ...`: the spawn start method's
guarantee, never a fork of a process that holds a Zenoh session), started with the same command a
user types to run one service by hand. stdout/stderr go to <out>/logs/<instance>.log. Stopping
escalates: wait, SIGCONT + SIGTERM (a frozen service wakes and closes its files), SIGKILL.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path


@dataclass
class ServiceProcess:
    instances: tuple[str, ...]  # the services it serves (several: contracts.scenario.Deployment)
    proc: subprocess.Popen
    log_path: Path

    @property
    def name(self) -> str:
        return "+".join(self.instances)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def exited(self) -> int | None:
        return self.proc.poll()

    def log_tail(self, lines: int = 8) -> str:
        try:
            text = self.log_path.read_text(errors="replace").strip().splitlines()
        except OSError:
            return ""
        return "\n".join(text[-lines:])


@dataclass(frozen=True)
class Bus:
    """How a started service joins the run's bus."""

    connect: str  # the router
    credentials: Path | None = None  # its credential file (services.runtime.security)
    listen: str | None = None  # where it listens as a peer
    peers: tuple[str, ...] = ()  # the services it links to directly


def service_args(instances: Sequence[str], connect: str, run_id: str, scenario: str | Path,
                 out: str | Path) -> list[str]:
    """The `usvcosim` arguments that run `instances` in one process, as a compose container runs them
    (services.runtime.containers; every value as --option=value, so a value can never be read as an option)."""
    return ["service", *instances, f"--connect={connect}", f"--run={run_id}", f"--scenario={scenario}",
            f"--out={out}"]


def service_command(instances: tuple[str, ...], run_id: str, scenario_json: Path, out_dir: Path,
                    buses: list[Bus]) -> list[str]:
    """The command a user types to run these services (one process) by hand: `service_args`, and what the
    run's bus adds. The buses differ only in each service's credentials and listener."""
    bus = buses[0]
    cmd = [sys.executable, "-m", "usvcosim", *service_args(instances, bus.connect, run_id, scenario_json, out_dir)]
    if bus.credentials is not None:
        cmd.append(f"--credentials={','.join(str(b.credentials) for b in buses)}")
    if bus.listen:
        cmd.append(f"--listen={','.join(str(b.listen) for b in buses)}")
    if bus.peers:
        cmd.append(f"--peers={','.join(bus.peers)}")
    return cmd


def start(instances: tuple[str, ...], run_id: str, scenario_json: Path, out_dir: Path, buses: list[Bus],
          env: dict[str, str] | None = None, prefix: list[str] | None = None) -> ServiceProcess:
    """One process serving `instances`, each on its bus; its log is <out>/logs/<a>+<b>....log. `prefix`: what
    runs the command elsewhere (`ip netns exec NS`: on a host of its own; it execs, so the pid is the
    service's)."""
    logs = out_dir / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    log_path = logs / f"{'+'.join(i.replace('@', '.') for i in instances)}.log"
    fh = open(log_path, "wb")
    child_env = dict(os.environ, **(env or {}), PYTHONUNBUFFERED="1", USVCOSIM_PARENT_PID=str(os.getpid()))
    proc = subprocess.Popen([*(prefix or []), *service_command(instances, run_id, scenario_json, out_dir, buses)],
                            stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=child_env,
                            start_new_session=True)
    fh.close()
    return ServiceProcess(instances, proc, log_path)


def stop_all(procs: list[ServiceProcess], grace_s: float = 10.0, term_s: float = 3.0) -> None:
    """Wait up to grace_s for every process to exit; then SIGCONT and SIGTERM (a frozen process is woken,
    so it can still close its files at a safe point) and up to term_s; then SIGKILL."""
    deadline = time.monotonic() + grace_s
    for p in procs:
        try:
            p.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass
    for signals, wait_s in (((signal.SIGCONT, signal.SIGTERM), term_s), ((signal.SIGKILL,), 3.0)):
        alive = [p for p in procs if p.proc.poll() is None]
        for p in alive:
            for sig in signals:
                try:
                    p.proc.send_signal(sig)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + wait_s
        for p in alive:
            try:
                p.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
