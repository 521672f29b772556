"""Debian's chromium for the browser tests (Playwright drives it through `executable_path`; its own
browser download does not work offline). On a fresh machine of this project's kind the tests install it
themselves, as root through apt, once per machine (a lock file keeps two test sessions from installing
it at once): the README's test command needs nothing installed by hand."""

from __future__ import annotations

import fcntl
import os
import shutil
import subprocess
from pathlib import Path

import pytest

LOCK = Path("/tmp/usvcosim-chromium-install.lock")
INSTALL_TIMEOUT_S = 1200


def find() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def chromium() -> str:
    """The path of a chromium to drive, installing Debian's package first where it is missing; a skip
    saying what to install where this process cannot (not root, no apt)."""
    if found := find():
        return found
    if os.geteuid() != 0 or shutil.which("apt-get") is None:
        pytest.skip("needs Debian's chromium: apt-get install chromium (as root; the tests do it when run as root)")
    with open(LOCK, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # another test session may be installing it now
        if (found := find()) is None:
            env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
            wait = ["-o", "DPkg::Lock::Timeout=600"]
            for cmd in (["apt-get", *wait, "update", "-qq"], ["apt-get", *wait, "install", "-y", "-qq", "chromium"]):
                proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=INSTALL_TIMEOUT_S)
                assert proc.returncode == 0, f"{' '.join(cmd)} failed:\n{proc.stdout}\n{proc.stderr}"
            found = find()
    assert found, "apt-get installed chromium, but no chromium command is on PATH"
    return found
