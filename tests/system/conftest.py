"""Fixtures of the system tests."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def in_process_run(tmp_path_factory) -> Callable[[str], Path]:
    """`usvcosim run scenarios/NAME --in-process --no-plots`, once per scenario a session, its folder: the
    golden hashes (test_golden) and the thesis suite's checks (test_colav_suite) read the same run."""
    done: dict[str, Path] = {}

    def run(name: str) -> Path:
        if name not in done:
            out = tmp_path_factory.mktemp(name.replace("/", "-").removesuffix(".toml"))
            proc = subprocess.run([sys.executable, "-m", "usvcosim", "run", str(ROOT / "scenarios" / name), "--out",
                                   str(out), "--quiet", "--no-plots", "--in-process"], capture_output=True, text=True,
                                  timeout=300, cwd=ROOT)
            assert proc.returncode == 0, proc.stderr
            done[name] = out
        return done[name]

    return run
