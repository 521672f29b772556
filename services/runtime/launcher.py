"""Start service processes and make sure none is left behind.

Each service is a fresh interpreter (`python -m usvcosim service ...`: the spawn start method's
guarantee, never a fork of a process that holds a Zenoh session), started with the same command a
user types to run one service by hand. stdout/stderr go to <out>/logs/<instance>.log.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path


@dataclass
class ServiceProcess:
    instance: str
    proc: subprocess.Popen
    log_path: Path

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


def service_command(instance: str, connect: str, run_id: str, scenario_json: Path, out_dir: Path) -> list[str]:
    return [sys.executable, "-m", "usvcosim", "service", instance, "--connect", connect, "--run", run_id,
            "--scenario", str(scenario_json), "--out", str(out_dir)]


def start(instance: str, connect: str, run_id: str, scenario_json: Path, out_dir: Path) -> ServiceProcess:
    logs = out_dir / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    log_path = logs / f"{instance.replace('@', '.')}.log"
    fh = open(log_path, "wb")
    env = dict(os.environ, PYTHONUNBUFFERED="1", USVCOSIM_PARENT_PID=str(os.getpid()))
    proc = subprocess.Popen(service_command(instance, connect, run_id, scenario_json, out_dir),
                            stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                            start_new_session=True)
    fh.close()
    return ServiceProcess(instance, proc, log_path)


def stop_all(procs: list[ServiceProcess], grace_s: float = 10.0) -> None:
    """Wait up to grace_s for every process to exit, then SIGTERM, then SIGKILL."""
    deadline = time.monotonic() + grace_s
    for p in procs:
        try:
            p.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass
    for sig, wait_s in ((signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
        alive = [p for p in procs if p.proc.poll() is None]
        for p in alive:
            try:
                p.proc.send_signal(sig)
            except ProcessLookupError:
                pass
        for p in alive:
            try:
                p.proc.wait(timeout=wait_s)
            except subprocess.TimeoutExpired:
                pass
