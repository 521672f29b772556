"""A run that says `completed` has all its data; one that does not says who and what it has, and leaves
what was written readable: a stalled or frozen recorder, a full disk, SIGTERM and Ctrl-C."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import some_slow
from procs import pid_of

from usvcosim.services.results.recording import is_complete, read_messages
from usvcosim.services.results.timeseries import read_timeseries

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "autopilot-step.toml"


def start(out: Path, *extra: str, env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "usvcosim", "run", str(SCENARIO), "--out", str(out), "--quiet",
                             "--no-plots", *extra], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)


def wait_ready(out: Path, proc: subprocess.Popen, timeout_s: float = 60.0) -> None:
    """Until every service is up and the clock runs (run.json says ready)."""
    deadline = time.monotonic() + timeout_s
    while not (out / "run.json").exists() or not json.loads((out / "run.json").read_text() or "{}").get("ready"):
        assert time.monotonic() < deadline and proc.poll() is None, proc.poll()
        time.sleep(0.02)


def rows(out: Path) -> int:
    return len(read_timeseries(out / "timeseries.csv")["t_s"])


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def test_a_recorder_frozen_to_the_end_fails_the_run_naming_it_and_its_rows(tmp_path):
    out = tmp_path / "run"
    proc = start(out, "--set", "simulation.duration_s=600")
    try:
        pid = pid_of(out, "recorder")
        wait_ready(out, proc)
        os.kill(pid, signal.SIGSTOP)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, err
    s = summary(out)
    assert not s["completed"] and s["failure"]["service"] == "recorder"
    assert "of 6000 steps" in s["failure"]["reason"], s["failure"]
    have = s["services"]["recorder"]["steps"]
    assert have is not None and have < 6000 and rows(out) == have  # the summary says what the file holds
    assert is_complete(out / "recording.mcap")  # woken and stopped, it closed its files


def test_a_recorder_frozen_for_a_while_catches_up_and_the_run_completes(tmp_path):
    out = tmp_path / "run"
    proc = start(out, "--set", "simulation.duration_s=600")
    try:
        pid = pid_of(out, "recorder")
        wait_ready(out, proc)
        os.kill(pid, signal.SIGSTOP)
        time.sleep(3.0)  # the plant/controller loop runs on without it
        os.kill(pid, signal.SIGCONT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    s = summary(out)
    assert s["completed"] and s["services"]["recorder"]["steps"] == 6000 and rows(out) == 6000
    assert is_complete(out / "recording.mcap")


@pytest.mark.parametrize("when", ["while the clock runs", "after the clock finished"])
def test_a_full_disk_fails_the_run_naming_the_recorder_and_leaves_the_files_readable(tmp_path, when):
    out = tmp_path / "run"
    # 10 ms a row: the clock's 600 steps are done long before the recorder reaches row 300, so the disk
    # fills while the recorder drains its queue in the stop protocol
    slow = ";recorder:slow_ms=10" if when == "after the clock finished" else ""
    env = dict(os.environ, USVCOSIM_FAULTS=f"recorder:disk_full_after=300{slow}")
    proc = start(out, "--set", "simulation.duration_s=60", env=env)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1 and "Traceback" not in err, err
    s = summary(out)
    assert s["failure"]["service"] == "recorder" and "No space left on device" in s["failure"]["reason"]
    assert 300 >= rows(out) > 0 and sum(1 for _ in read_messages(out / "recording.mcap")) > 0


@pytest.fixture
def tiny_disk(tmp_path):
    """A 400 kB tmpfs (needs root and the right to mount, else skipped: the injected fault above still runs)."""
    mount = tmp_path / "tiny"
    mount.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=400k", "tmpfs", str(mount)],
                                           capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], capture_output=True)


@pytest.mark.parametrize("mode", [[], ["--in-process"]], ids=["distributed", "in-process"])
def test_a_really_full_disk_gives_a_one_line_reason_and_readable_files(tiny_disk, mode):
    out = tiny_disk / "run"
    proc = start(out, *mode, "--set", "simulation.duration_s=600")
    _, err = proc.communicate(timeout=120)
    # the MCAP writer's own record of each message it could not write (quoting Python's traceback) is
    # not the user's to read: the recorder's reason is
    assert proc.returncode == 1 and "Traceback" not in err and "McapError" not in err, err
    assert "No space left on device" in err
    assert not (out / "summary.json.part").exists()
    if (out / "summary.json").exists():
        assert summary(out)["failure"]["service"] == "recorder"
    assert rows(out) > 0  # the rows that reached the disk read back
    sum(1 for _ in read_messages(out / "recording.mcap"))  # and the recording's whole chunks do


def test_sigterm_stops_the_run_like_ctrl_c_with_a_summary_and_exit_143(tmp_path):
    out = tmp_path / "run"
    proc = start(out, "--set", "simulation.duration_s=100000")
    try:
        wait_ready(out, proc)
        time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143 and "Traceback" not in err, err
    s = summary(out)
    assert (s["failure"]["service"], s["failure"]["reason"]) == ("runner", "terminated (SIGTERM)")
    info = json.loads((out / "run.json").read_text())
    assert info["ready"] is False and info["finished"] is True
    assert rows(out) == s["steps"] > 0  # the file and the summary agree


@pytest.mark.parametrize("after_s", [0.25, 0.8])
def test_ctrl_c_during_start_up_is_a_message_not_a_traceback(tmp_path, after_s):
    """0.25 s: while the command's imports load (pydantic, zenoh; longer on a loaded machine, where a
    Ctrl-C there was once a traceback and exit -2), 0.8 s: inside the plan / the router's opening."""
    out = tmp_path / "run"
    proc = start(out)
    time.sleep(after_s)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err, err


def test_a_ctrl_c_inside_a_string_exec_still_exits_130(tmp_path):
    """dataclasses and pydantic build classes with exec() of a string while they import; a Ctrl-C caught
    after one (CPython marks it unhandled there, and `python -m` then exits by SIGINT) made the command
    die with -2 after it had said `interrupted`. Here a command whose work is such an exec, interrupted
    inside it, run as `python -m` like the runner runs it."""
    (tmp_path / "interrupted_in_exec.py").write_text(
        "import argparse\n"
        "import usvcosim.cli as cli\n"
        "def work(args):\n"
        "    exec('import os, signal, time\\nos.kill(os.getpid(), signal.SIGINT)\\ntime.sleep(5)')\n"
        "def parser():\n"
        "    p = argparse.ArgumentParser()\n"
        "    p.set_defaults(func=work)\n"
        "    return p\n"
        "cli.build_parser = parser\n"
        "raise SystemExit(cli.main([]))\n")
    proc = subprocess.run([sys.executable, "-m", "interrupted_in_exec"], capture_output=True, text=True, timeout=60,
                          cwd=tmp_path)
    assert proc.returncode == 130 and "usvcosim: interrupted" in proc.stderr, (proc.returncode, proc.stderr)


def test_the_runs_temporary_folder_is_gone_even_after_a_plant_was_killed(tmp_path):
    out = tmp_path / "run"
    proc = start(out, "--set", "simulation.duration_s=100000")
    try:
        pid = pid_of(out, "plant@odin")
        wait_ready(out, proc)
        os.kill(pid, signal.SIGKILL)
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    run_id = summary(out)["run_id"]
    leftovers = [p for p in Path(os.environ.get("TMPDIR", "/tmp")).glob(f"usvcosim-{run_id}-*")]
    assert proc.returncode == 1 and leftovers == []
    shutil.rmtree(out, ignore_errors=True)


@pytest.mark.parametrize("duration_s", some_slow([60.0, 120.0], fast=[60.0]))
def test_a_recorder_frozen_across_the_end_of_the_run_still_gets_every_row(tmp_path, duration_s):
    """The members finish the run while the recorder is frozen (less than Zenoh's 5 s block-before-close):
    what they have not yet delivered to it waits in their sessions. The observers are stopped first and
    the members keep their sessions until then (a member that closed at the stop dropped its backlog:
    a recorder behind the clock had 6,246 of 7,000 rows)."""
    out = tmp_path / "run"
    proc = start(out, "--set", f"simulation.duration_s={duration_s}")
    try:
        pid = pid_of(out, "recorder")
        wait_ready(out, proc)
        os.kill(pid, signal.SIGSTOP)
        time.sleep(4.0)  # the run's steps are done meanwhile (about a second of work)
        os.kill(pid, signal.SIGCONT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.kill(pid, signal.SIGCONT)
            proc.kill()
    steps = round(duration_s / 0.1)
    assert proc.returncode == 0, err
    s = summary(out)
    assert s["completed"] and s["services"]["recorder"]["steps"] == steps and rows(out) == steps
    assert is_complete(out / "recording.mcap")
