"""An in-process run with its observers in processes of their own (services.runtime.observer_process):
the same files byte for byte as with the recorder inline, and every way the observer process can fail
named, with what was written readable; it never outlives the run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from collections import defaultdict
from pathlib import Path

import pytest

from usvcosim.contracts.scenario_file import load_scenario
from usvcosim.services.results.recording import is_complete, read_messages
from usvcosim.services.results.timeseries import read_timeseries
from usvcosim.services.runtime import preflight
from usvcosim.services.runtime.runner import run_scenario

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = ROOT / "scenarios" / "default.toml"
SHORT = ["simulation.duration_s=100", "output.plots=false"]  # 1,000 steps
#: In the environment of every run these tests start, inherited by the processes it starts: the observer
#: processes counted are this test session's only, not another run's of the project on the same machine.
MARK = f"USVCOSIM_TEST_MARK={uuid.uuid4().hex}"


def by_topic(path: Path) -> dict[str, list[tuple[int, object]]]:
    """Each channel's messages in order, at their log times; a JSON message without its header's wall-clock
    send time (the one field two runs cannot share)."""
    out: dict[str, list[tuple[int, object]]] = defaultdict(list)
    for channel, message in read_messages(path):
        data: object = message.data
        if channel.message_encoding == "json":
            data = json.loads(message.data)
            data["header"].pop("sent_ns")  # type: ignore[index]
        out[channel.topic].append((message.log_time, data))
    return dict(out)


def rows(out: Path) -> int:
    return len(read_timeseries(out / "timeseries.csv")["t_s"])


@pytest.mark.parametrize("extra", [[], ["links.sensor.delay_s=0.3", "links.sensor.loss=0.2",
                                        "links.radio.delay_s=0.5"]], ids=["default", "lossy links"])
def test_the_files_are_the_same_as_with_the_recorder_inline(tmp_path, extra):
    sc = load_scenario(DEFAULT, SHORT + extra)
    inline = run_scenario(sc, tmp_path / "inline", in_process=True, run_id="same", observer_processes=False)
    apart = run_scenario(sc, tmp_path / "apart", in_process=True, run_id="same", observer_processes=True)
    assert inline.summary.completed and apart.summary.completed
    a, b = (tmp_path / "inline" / "timeseries.csv").read_bytes(), (tmp_path / "apart" / "timeseries.csv").read_bytes()
    assert a == b and rows(tmp_path / "apart") == sc.simulation.steps
    assert is_complete(tmp_path / "apart" / "recording.mcap")
    assert by_topic(tmp_path / "inline" / "recording.mcap") == by_topic(tmp_path / "apart" / "recording.mcap")
    s, t = inline.summary, apart.summary
    assert s.services["recorder"] == t.services["recorder"] and s.links == t.links
    assert (s.collision, s.collisions, s.path, s.formation) == (t.collision, t.collisions, t.path, t.formation)


def test_runs_whose_observers_take_in_enough_messages_put_them_apart():
    # the default scenario publishes 9 keys a step, two vessels under autopilot 4
    assert preflight.observers_apart(load_scenario(DEFAULT))  # 7,000 steps: 63,000 messages
    assert not preflight.observers_apart(load_scenario(DEFAULT, ["simulation.duration_s=10"]))
    autopilot = ROOT / "scenarios" / "autopilot-step.toml"
    assert not preflight.observers_apart(load_scenario(autopilot, ["simulation.duration_s=600"]))  # 24,000
    assert preflight.observers_apart(load_scenario(autopilot, ["simulation.duration_s=1200"]))  # 48,000


def cli(out: Path, *extra: str, faults: str = "") -> subprocess.CompletedProcess:
    env = dict(os.environ, USVCOSIM_FAULTS=faults, **marked())
    return subprocess.run([sys.executable, "-m", "usvcosim", "run", str(DEFAULT), "--out", str(out), "--quiet",
                           "--no-plots", "--in-process", *extra], cwd=ROOT, capture_output=True, text=True,
                          env=env, timeout=180)


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def marked() -> dict[str, str]:
    name, value = MARK.split("=")
    return {name: value}


def observer_pids() -> list[int]:
    """The observer processes of the runs these tests started (their environment holds MARK)."""
    pids = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                if (b"usvcosim.services.runtime.observer_process" in (proc / "cmdline").read_bytes()
                        and MARK.encode() in (proc / "environ").read_bytes().split(b"\0")):
                    pids.append(int(proc.name))
            except OSError:
                continue
    return pids


@pytest.mark.parametrize(("fault", "reason", "written"), [
    ("recorder:fail_build", "injected fault: the core cannot be built", 0),
    ("recorder:fail_at=3000", "RuntimeError: injected fault at step 3000", 3000),
    ("recorder:disk_full_after=2000", "No space left on device", 2000),
    ("recorder:exit_at=3000", "process exited with code 70", None),
], ids=["cannot start", "raises", "full disk", "dies"])
def test_a_failing_observer_process_stops_the_run_with_its_name(tmp_path, fault, reason, written):
    out = tmp_path / "run"
    proc = cli(out, faults=fault)  # 7,000 steps: the recorder is apart
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "recorder failed" in proc.stderr
    s = summary(out)
    assert not s["completed"] and s["failure"]["service"] == "recorder" and reason in s["failure"]["reason"]
    assert s["steps"] < 7000  # it stopped the run, which did not go on to the end
    if written == 0:  # it never made its files, and the run never stepped
        assert s["steps"] == 0 and not (out / "timeseries.csv").exists()
    elif written is None:  # killed: the rows it had flushed (at most FLUSH_S of wall time lost) read back
        assert 0 < rows(out) < 3000 and s["steps"] >= 3000
    else:
        assert rows(out) == written == s["services"]["recorder"]["steps"]
    if written:
        assert sum(1 for _ in read_messages(out / "recording.mcap")) > 0
    assert not observer_pids()


def start_long(out: Path, **popen: object) -> subprocess.Popen:
    """A 30,000-step in-process run of the default scenario from the command line (the recorder apart)."""
    return subprocess.Popen([sys.executable, "-m", "usvcosim", "run", str(DEFAULT), "--out", str(out), "--quiet",
                             "--no-plots", "--in-process", "--set", "simulation.duration_s=3000"], cwd=ROOT,
                            env=dict(os.environ, **marked()), **popen)  # type: ignore[call-overload]


def wait_rows(out: Path, proc: subprocess.Popen, n: int, timeout_s: float = 60.0) -> None:
    """Until the run's timeseries.csv holds more than n rows (the run still going)."""
    deadline = time.monotonic() + timeout_s
    while not ((out / "timeseries.csv").exists() and rows(out) > n):
        assert proc.poll() is None and time.monotonic() < deadline, proc.poll()
        time.sleep(0.1)


def test_ctrl_c_ends_the_run_and_the_observer_writes_every_completed_step(tmp_path):
    out = tmp_path / "run"
    proc = start_long(out, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        wait_rows(out, proc, 1000)
        os.killpg(proc.pid, signal.SIGINT)  # the terminal's Ctrl-C reaches the whole group
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and "Traceback" not in err, err
    s = summary(out)
    assert s["failure"]["service"] == "runner" and s["failure"]["reason"] == "interrupted"
    assert rows(out) == s["steps"] == s["services"]["recorder"]["steps"] > 1000
    assert is_complete(out / "recording.mcap")


def test_the_observer_process_ends_when_the_run_is_killed(tmp_path):
    out = tmp_path / "run"
    proc = start_long(out, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_rows(out, proc, 1000)
        assert observer_pids()
        proc.kill()
        proc.wait(10)
        deadline = time.monotonic() + 20
        while observer_pids():
            assert time.monotonic() < deadline, "the observer process outlived its run"
            time.sleep(0.1)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert rows(out) > 1000  # what it had written reads back
    assert is_complete(out / "recording.mcap")  # it closed its files when the run went away


def test_a_stalled_observer_process_stops_the_run_within_the_barrier_timeout(tmp_path):
    out = tmp_path / "run"
    t0 = time.monotonic()
    # step 2000 takes 60 s: the run fills the socket's buffer, then waits barrier_timeout_s for room
    proc = cli(out, "--set", "simulation.barrier_timeout_s=2", faults="recorder:slow_ms=60000;recorder:slow_at=2000")
    took = time.monotonic() - t0
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    s = summary(out)
    assert s["failure"]["service"] == "recorder" and "stalled" in s["failure"]["reason"]
    assert took < 40  # not the 60 s the stalled step takes: it was killed
    assert 0 < rows(out) <= 2000 < s["steps"]  # the rows it had flushed read back
    assert not observer_pids()


def test_an_observer_process_that_cannot_be_started_runs_inline_instead(tmp_path, monkeypatch, capsys):
    from usvcosim.services.runtime import observer_process

    def no_process(*args, **kwargs):
        raise OSError(11, "Resource temporarily unavailable")

    monkeypatch.setattr(observer_process.subprocess, "Popen", no_process)
    sc = load_scenario(DEFAULT, SHORT)
    result = run_scenario(sc, tmp_path / "run", in_process=True, observer_processes=True)
    assert result.summary.completed and rows(tmp_path / "run") == sc.simulation.steps
    assert "recorder runs in the run's process" in capsys.readouterr().err
