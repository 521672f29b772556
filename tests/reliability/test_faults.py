"""Each service kind in turn - and the router - killed, frozen or slowed in a running run: the run ends
in a failure that names it, everything stops within 3 s of the moment the runner knew, no service is
left behind, and the files open. A slow service changes the wall time, never the numbers."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import some_slow
from procs import pid_of, service_pids
from test_data import wait_ready

from usvcosim.services.results.recording import read_messages
from usvcosim.services.results.timeseries import read_timeseries
from usvcosim.services.runtime.session import free_port

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = ROOT / "scenarios" / "default.toml"
#: The requirement: once a failure is known, the run is over within 3 s.
STOP_WITHIN_S = 3.0
#: How long a frozen service may go unnoticed: the barrier timeout set below, or the Zenoh session's
#: lease (10 s) for an observer outside the barrier, plus a second for the check.
BARRIER_TIMEOUT_S = 3.0
LEASE_S = 10.0


def start(out: Path, *extra: str, env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "usvcosim", "run", str(DEFAULT), "--out", str(out), "--quiet",
                             "--no-plots", "--set", "simulation.duration_s=100000", "--set",
                             f"simulation.barrier_timeout_s={BARRIER_TIMEOUT_S}", *extra], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def running(out: Path, proc: subprocess.Popen, rows: int = 100, timeout_s: float = 60.0) -> None:
    """Until the run has recorded `rows` rows (well past start-up)."""
    wait_ready(out, proc)
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            have = len((out / "timeseries.csv").read_text().splitlines()) - 1
        except OSError:
            have = 0
        if have >= rows:
            return
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.05)


def check_ended(out: Path, proc: subprocess.Popen, who: str, injected_ns: int, detect_within_s: float) -> dict:
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1 and "Traceback" not in err, err
    s = json.loads((out / "summary.json").read_text())
    f = s["failure"]
    assert f["service"] == who, f
    assert (f["detected_at_ns"] - injected_ns) / 1e9 <= detect_within_s, f
    assert f["stop_s"] <= STOP_WITHIN_S, f
    assert f"run stopped after {s['steps']} steps: {who} failed" in err and "usvcosim: completed" not in err, err
    assert service_pids(s["run_id"]) == []
    assert len(read_timeseries(out / "timeseries.csv")["t_s"]) > 0
    assert sum(1 for _ in read_messages(out / "recording.mcap")) > 0
    return s


KINDS = ["plant@odin", "controller@frigg", "colav", "traffic", "recorder"]
#: a process of its own for each service, so the one killed or frozen is the one named (the default
#: scenario's `auto` placement shares one process among the members: the test after these)
PER_SERVICE = ("--set", 'deployment.processes="per-service"')


@pytest.mark.parametrize("who", some_slow(KINDS, fast=["plant@odin", "colav", "recorder"]))
def test_a_killed_service_is_named_and_the_run_stops(tmp_path, who):
    out = tmp_path / "run"
    proc = start(out, *PER_SERVICE)
    try:
        pid = pid_of(out, who)
        running(out, proc)
        injected = time.time_ns()
        os.kill(pid, signal.SIGKILL)
        check_ended(out, proc, who, injected, detect_within_s=2.0)
    finally:
        if proc.poll() is None:
            proc.kill()


@pytest.mark.parametrize("who", some_slow(KINDS, fast=["plant@odin", "recorder"]))
def test_a_frozen_service_is_named_and_the_run_stops(tmp_path, who):
    out = tmp_path / "run"
    proc = start(out, *PER_SERVICE)
    try:
        pid = pid_of(out, who)
        running(out, proc)
        injected = time.time_ns()
        os.kill(pid, signal.SIGSTOP)
        # a barrier member is missed by the barrier; the recorder (an observer) stalls the loop through
        # its full queue until its lease runs out
        check_ended(out, proc, who, injected, detect_within_s=max(BARRIER_TIMEOUT_S, LEASE_S) + 2.0)
    finally:
        if proc.poll() is None:
            proc.kill()


SHARED = ("traffic", "colav", "controller@odin", "controller@frigg", "plant@odin", "plant@frigg")


@pytest.mark.parametrize("signal_", [signal.SIGKILL, signal.SIGSTOP], ids=["killed", "frozen"])
@pytest.mark.parametrize("placement, group", [
    ('deployment.processes="per-vessel"', ("controller@odin", "plant@odin")),
    ("", SHARED),  # the default scenario's `auto`: every member in one process
], ids=["per-vessel", "auto"])
def test_a_process_serving_several_is_named_by_its_services_and_the_run_stops(tmp_path, signal_, placement, group):
    """plant@odin shares a process (with controller@odin per vessel; with every member in the default
    scenario's `auto` placement). Killed or frozen, the failure names one of them and says who else it
    served; everything ends."""
    out = tmp_path / "run"
    proc = start(out, *(("--set", placement) if placement else ()))
    try:
        pid = pid_of(out, "plant@odin")
        running(out, proc)
        injected = time.time_ns()
        os.kill(pid, signal_)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 1 and "Traceback" not in err, err
        s = json.loads((out / "summary.json").read_text())
        f = s["failure"]
        assert f["service"] in group, f
        assert f"the process of {', '.join(group)}" in f["reason"], f
        assert (f["detected_at_ns"] - injected) / 1e9 <= BARRIER_TIMEOUT_S + 2.0, f
        assert f["stop_s"] <= STOP_WITHIN_S, f
        assert service_pids(s["run_id"]) == []
        assert len(read_timeseries(out / "timeseries.csv")["t_s"]) > 0
    finally:
        if proc.poll() is None:
            proc.kill()


@pytest.mark.parametrize("who, placement", some_slow(
    [(w, p) for p in ("per-service", "auto") for w in ("plant@odin", "controller@frigg")],
    fast=[("plant@odin", "per-service"), ("controller@frigg", "auto")]))
def test_a_core_that_does_not_return_from_its_step_is_named_not_those_waiting_for_it(tmp_path, who, placement):
    """The core sleeps in step 200; the barrier names it, not the first of the members waiting for its
    outputs (COLAV, alphabetically before either). Alone in its process, the Zenoh thread it sleeps on
    is most often the one its ping would be answered on: the process does not answer; when Zenoh hands
    the runner's ping to another of its threads, the answer says it is inside step 200 (seen on a slow
    machine, the tree before this change too). Sharing a process (`auto` here: every member in one),
    the others' sessions answer for it: it is inside step 200."""
    out = tmp_path / "run"
    env = dict(os.environ, USVCOSIM_FAULTS=f"{who}:slow_at=200;{who}:slow_ms=600000")
    proc = start(out, "--set", f'deployment.processes="{placement}"', env=env)
    t0 = time.monotonic()
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1 and "Traceback" not in err, err
    s = json.loads((out / "summary.json").read_text())
    f = s["failure"]
    assert f["service"] == who, f
    inside = "its step 200 has not returned for"
    assert any(r in f["reason"] for r in (("its process does not answer", inside) if placement == "per-service"
                                          else (inside,))), f
    assert time.monotonic() - t0 < 60, "the run ends long before the core would return"
    assert service_pids(s["run_id"]) == []


def test_the_router_going_away_is_named_and_the_run_stops(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = subprocess.Popen([sys.executable, str(Path(__file__).with_name("zenoh_router.py")), endpoint],
                              stdout=subprocess.PIPE, text=True)
    out = tmp_path / "run"
    try:
        assert router.stdout.readline().strip() == "up"
        proc = start(out, "--connect", endpoint)
        try:
            running(out, proc)
            injected = time.time_ns()
            router.kill()
            check_ended(out, proc, "router", injected, detect_within_s=2.0)
        finally:
            if proc.poll() is None:
                proc.kill()
    finally:
        router.kill()


def _short_default_run(out: Path, env: dict[str, str] | None = None) -> bytes:
    proc = subprocess.run([sys.executable, "-m", "usvcosim", "run", str(DEFAULT), "--out", str(out), "--quiet",
                           "--no-plots", "--set", "simulation.duration_s=30"], cwd=ROOT, capture_output=True,
                          text=True, env=env, timeout=180)
    assert proc.returncode == 0, proc.stderr
    return (out / "timeseries.csv").read_bytes()


@pytest.fixture(scope="module")
def normal_timeseries(tmp_path_factory) -> bytes:
    return _short_default_run(tmp_path_factory.mktemp("normal"))


@pytest.mark.parametrize("who", some_slow(["plant@odin", "controller@odin", "colav", "traffic", "recorder"],
                                           fast=["plant@odin", "recorder"]))
def test_a_slow_service_changes_the_wall_time_not_the_numbers(tmp_path, who, normal_timeseries):
    slow = _short_default_run(tmp_path / "slow", dict(os.environ, USVCOSIM_FAULTS=f"{who}:slow_ms=5"))
    assert slow == normal_timeseries
