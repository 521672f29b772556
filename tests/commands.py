"""The command as a user types it, for the tests of what a user gets wrong: run it, and check that it
refused with exit 2 and one message naming the mistake, having started nothing."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def usvcosim(*args: str, cwd: Path = ROOT, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usvcosim", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout)


def refused(proc: subprocess.CompletedProcess, *needles: str) -> None:
    """exit 2, a one-message error naming what is wrong, no traceback."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr and "usvcosim: error:" in proc.stderr, proc.stderr
    for n in needles:
        assert n in proc.stderr, (n, proc.stderr)


def nothing_started(out: Path) -> None:
    assert not (out / "logs").exists() and not (out / "summary.json").exists()
