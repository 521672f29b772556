"""`usvcosim --version`: what a bug report needs, in one line, the package's own version first."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_version_names_the_package_python_and_the_libraries_it_runs_on():
    proc = subprocess.run([sys.executable, "-m", "usvcosim", "--version"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    line = proc.stdout.strip()
    assert line.startswith(f"usvcosim {version} (Python {sys.version.split()[0]}; eclipse-zenoh 1.10."), line
    assert "fmpy " in line and "pydantic 2." in line and line.endswith("algorithms: pure Python"), line
