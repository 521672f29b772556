"""The real multi-process system on loopback: runner + router + clock, plant, two controllers,
recorder, each service its own process talking over Zenoh."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from conftest import rewrite_model_description
from procs import service_pids

from usvcosim.services.results.timeseries import read_timeseries
from usvcosim.services.runtime import priority

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "autopilot-step.toml"
RUN_TIMEOUT_S = 180


def usvcosim(*args: str, timeout: float = RUN_TIMEOUT_S) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usvcosim", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


def run(out: Path, *extra: str) -> subprocess.CompletedProcess:
    return usvcosim("run", str(SCENARIO), "--out", str(out), "--quiet", *extra)


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def no_service_left(run_id: str) -> bool:
    return not [p for p in service_pids(run_id)]


@pytest.fixture(scope="module")
def distributed(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("distributed")
    proc = run(out)
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.fixture(scope="module")
def in_process(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("inprocess")
    proc = run(out, "--in-process", "--no-plots")
    assert proc.returncode == 0, proc.stderr
    return out


def test_distributed_run_tracks_speed_and_heading_steps(distributed):
    d = read_timeseries(distributed / "timeseries.csv")
    at = lambda s: int(round(s / 0.1))  # noqa: E731
    assert len(d["t_s"]) == 1200
    for v in ("odin", "frigg"):
        assert d[f"{v}_surge_mps"][at(39.9)] == pytest.approx(5.0, abs=0.05)
        assert math.degrees(d[f"{v}_heading_rad"][at(70)]) == pytest.approx(45.0, abs=1.0)
        assert math.degrees(d[f"{v}_heading_rad"][at(119.9)]) == pytest.approx(0.0, abs=1.0)
        assert d[f"{v}_surge_mps"][at(119.9)] == pytest.approx(4.0, abs=0.05)
    # the formation keeps its 40 m spacing: both run the same plan from +-20 m
    gap = ((d["odin_north_m"] - d["frigg_north_m"]) ** 2 + (d["odin_east_m"] - d["frigg_east_m"]) ** 2) ** 0.5
    assert gap.min() == pytest.approx(40.0, abs=1e-6) and gap.max() == pytest.approx(40.0, abs=1e-6)


def test_distributed_equals_in_process_byte_for_byte(distributed, in_process):
    assert (distributed / "timeseries.csv").read_bytes() == (in_process / "timeseries.csv").read_bytes()


@pytest.mark.parametrize("layout", [("simulation.report_every=1",), ("simulation.report_every=7",),
                                    ('plant.placement="central"', 'formation.placement="central"'),
                                    ('deployment.processes="per-vessel"',),
                                    ('deployment.processes="shared"', "simulation.report_every=7")],
                         ids=["barrier-every-step", "report-every-7", "central-plant-and-controller",
                              "a-process-per-vessel", "one-shared-process"])
def test_results_do_not_depend_on_the_barrier_window_or_the_placement(in_process, tmp_path, layout):
    """Only stamped inputs decide a step: the clock's window (7 does not divide the 1200 steps), how
    vessels share cores and which services share a process (in-memory delivery between them) change
    the timing, never the numbers."""
    proc = run(tmp_path, "--no-plots", *(a for kv in layout for a in ("--set", kv)))
    assert proc.returncode == 0, proc.stderr
    assert summary(tmp_path)["completed"]
    assert (tmp_path / "timeseries.csv").read_bytes() == (in_process / "timeseries.csv").read_bytes()
    every = next((int(kv.split("=")[1]) for kv in layout if kv.startswith("simulation.report_every")), 50)
    members = [name for name in summary(tmp_path)["services"] if name != "recorder"]
    assert_clock_released_every_step(tmp_path / "recording.mcap", every, len(members))


def assert_clock_released_every_step(recording: Path, every: int, members: int) -> None:
    """The lockstep protocol, from the recording's send times: no command stamped k was computed
    before every barrier member had reported step r, the last report step with k <= r + 2N - 1
    (N = report_every; for N = 1, r = k - 1: the strict barrier)."""
    from mcap.reader import make_reader

    dones: dict[int, list[int]] = {}
    commands: dict[int, list[int]] = {}
    with open(recording, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            topic = channel.topic.rsplit("/", 1)[-1]
            if topic in ("done", "command"):
                h = json.loads(message.data)["header"]
                (dones if topic == "done" else commands).setdefault(h["step"], []).append(h["sent_ns"])
    assert len(commands) == 1200
    for k, sent in commands.items():
        r = max(0, -(-(k - 2 * every + 1) // every) * every)
        if k == 0:
            continue
        assert len(dones.get(r, [])) >= members, (k, r)  # plants and controllers (and the recorder at 0)
        assert min(sent) >= max(dones[r]), f"command {k} computed before step {r} was confirmed"


def test_two_distributed_runs_are_byte_identical(distributed, tmp_path):
    proc = run(tmp_path, "--no-plots")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "timeseries.csv").read_bytes() == (distributed / "timeseries.csv").read_bytes()


def test_summary_recording_and_plots(distributed):
    s = summary(distributed)
    assert s["completed"] is True and s["mode"] == "lockstep" and s["steps"] == 1200
    assert s["sim_time_s"] == 120.0 and s["plant"]["fmi_version"] == "2.0"
    assert set(s["services"]) == {"plant@odin", "plant@frigg", "controller@odin", "controller@frigg", "recorder"}
    for name, svc in s["services"].items():
        assert svc["steps"] == 1200 and svc["dropped_messages"] == 0, name
        assert svc["state"] == "stopped" and svc["exit_code"] == 0 and svc["pid"] > 0
    t = s["timing"]
    assert t["step_wall_p50_ms"] > 0 and t["step_wall_p99_ms"] >= t["step_wall_p50_ms"]
    assert t["deadline_misses"] == 0
    for plot in ("trajectory", "surge", "yaw_rate", "heading"):
        assert (distributed / "plots" / f"{plot}.png").stat().st_size > 10_000
    from mcap.reader import make_reader

    with open(distributed / "recording.mcap", "rb") as f:
        reader = make_reader(f)
        per_kind = Counter(channel.topic.rsplit("/", 1)[-1] for _, channel, _ in reader.iter_messages())
    assert per_kind["state"] == 2 * 1201 and per_kind["command"] == 2 * 1200  # initial states too
    # the clock confirms every report_every-th step (and step 0 and the last one): 4 barrier members
    every = 50  # simulation.report_every's default
    assert per_kind["done"] >= 4 * (1200 // every) + 1 and per_kind["tick"] >= 1200 // every
    assert no_service_left(s["run_id"])


@pytest.mark.parametrize("who", ["plant@odin", "controller@odin"])
def test_a_lost_message_is_recovered_by_the_barrier_resend(tmp_path, in_process, who):
    """Lost initial outputs reach neither the barrier nor the recorder (an observer): step 0 waits
    for everyone, re-sends, and the recording is complete."""
    env = dict(os.environ, USVCOSIM_FAULTS=f"{who}:lose_first")
    proc = subprocess.run([sys.executable, "-m", "usvcosim", "run", str(SCENARIO), "--out", str(tmp_path),
                           "--quiet", "--no-plots"], capture_output=True, text=True, timeout=RUN_TIMEOUT_S, cwd=ROOT,
                          env=env)
    assert proc.returncode == 0, proc.stderr
    s = summary(tmp_path)
    assert s["completed"] and s["timing"]["barrier_resends"] >= 1
    assert s["services"]["recorder"]["steps"] == 1200
    assert (tmp_path / "timeseries.csv").read_bytes() == (in_process / "timeseries.csv").read_bytes()


def test_fmi3_build_gives_the_same_run(in_process, tmp_path):
    proc = run(tmp_path, "--in-process", "--no-plots", "--set", "plant.fmi_version=3")
    assert proc.returncode == 0, proc.stderr
    assert summary(tmp_path)["plant"]["fmi_version"] == "3.0"
    assert (tmp_path / "timeseries.csv").read_bytes() == (in_process / "timeseries.csv").read_bytes()


def test_invalid_fmu_fails_before_any_process_starts(base_fmu, tmp_path):
    broken = rewrite_model_description(base_fmu, tmp_path / "broken.fmu",
                                       lambda xml: xml.replace('name="heading"', 'name="psi"'))
    out = tmp_path / "out"
    proc = run(out, "--set", f'plant.fmu="{broken}"')
    assert proc.returncode == 2
    assert "plant.variables.heading: no variable 'heading' (output, Real, rad" in proc.stderr
    assert not (out / "logs").exists()


def test_bad_scenario_fails_naming_the_key(tmp_path):
    proc = run(tmp_path / "out", "--set", "vessels[1].plan[0].speed_mps=-3")
    assert proc.returncode == 2
    assert "vessels[1].plan[0].speed_mps: Input should be greater than or equal to 0" in proc.stderr
    proc = usvcosim("validate", str(SCENARIO), "--set", "simulation.sped=1")
    assert proc.returncode == 2 and "simulation.sped: Extra inputs are not permitted" in proc.stderr


def test_validate_fmu_command(base_fmu):
    proc = usvcosim("validate-fmu", base_fmu)
    assert proc.returncode == 0 and "meets the plant interface" in proc.stdout


def _start_long_run(out: Path, *extra: str) -> tuple[subprocess.Popen, dict]:
    proc = subprocess.Popen([sys.executable, "-m", "usvcosim", "run", str(SCENARIO), "--out", str(out),
                             "--quiet", "--no-plots", "--set", "simulation.duration_s=100000", *extra],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not ((out / "run.json").exists() and json.loads((out / "run.json").read_text() or "{}").get("ready")):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "run did not start"
        time.sleep(0.05)
    return proc, json.loads((out / "run.json").read_text())


def _csv_rows(out: Path) -> int:
    try:
        return max(0, len((out / "timeseries.csv").read_text().splitlines()) - 1)
    except OSError:
        return 0


def _wait_rows(proc: subprocess.Popen, out: Path, rows: int, timeout_s: float = 60.0) -> None:
    """Until the running `proc` has recorded `rows` CSV rows."""
    deadline = time.monotonic() + timeout_s
    while _csv_rows(out) < rows:
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.05)


def test_killing_a_service_ends_the_run_with_its_name(tmp_path):
    """A process of its own (per-service): the default `auto` puts controller@odin and plant@odin in one
    here, and either may be named then (test_killing_a_shared_process_names_a_service_of_it_...)."""
    out = tmp_path / "out"
    proc, info = _start_long_run(out, "--set", 'deployment.processes="per-service"')
    try:
        _wait_rows(proc, out, 200)
        [pid] = service_pids(info["run_id"], "controller@odin")
        os.kill(pid, signal.SIGKILL)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1
    assert "controller@odin" in err
    s = summary(out)
    assert s["completed"] is False and s["failure"]["service"] == "controller@odin"
    assert 200 <= s["steps"] < 1_000_000
    d = read_timeseries(out / "timeseries.csv")  # readable up to the failure
    assert len(d["t_s"]) >= 200
    from mcap.reader import make_reader

    with open(out / "recording.mcap", "rb") as f:
        assert sum(1 for _ in make_reader(f).iter_messages()) > 200
    assert no_service_left(info["run_id"])


def test_a_core_that_raises_mid_run_ends_the_run_with_its_name(tmp_path):
    """The exception comes up on a Zenoh callback thread (plants step there): it must still end the
    service, be reported with its name and reason, and leave the files readable."""
    env = dict(os.environ, USVCOSIM_FAULTS="plant@frigg:fail_at=300")
    proc = subprocess.run([sys.executable, "-m", "usvcosim", "run", str(SCENARIO), "--out", str(tmp_path),
                           "--quiet", "--no-plots"], capture_output=True, text=True, timeout=RUN_TIMEOUT_S, cwd=ROOT,
                          env=env)
    assert proc.returncode == 1 and "plant@frigg" in proc.stderr
    s = summary(tmp_path)
    assert s["completed"] is False and s["failure"]["service"] == "plant@frigg"
    assert "injected fault at step 300" in s["failure"]["reason"]
    assert s["steps"] <= 300 and s["services"]["plant@frigg"]["state"] == "failed"
    # the recorder (an observer) keeps at least every confirmed step (200 or 250); rows 0..300 have inputs
    assert 200 <= len(read_timeseries(tmp_path / "timeseries.csv")["t_s"]) <= 301
    from mcap.reader import make_reader

    with open(tmp_path / "recording.mcap", "rb") as f:
        assert sum(1 for _ in make_reader(f).iter_messages()) > 1000
    assert no_service_left(s["run_id"])


def test_a_core_that_raises_in_a_shared_process_names_it_and_the_others_stop_cleanly(tmp_path):
    """Services in one process fail one by one, as separate processes do: the failed one reports why,
    the others serve on until the runner stops them, and nothing is left behind."""
    env = dict(os.environ, USVCOSIM_FAULTS="plant@frigg:fail_at=300")
    proc = subprocess.run([sys.executable, "-m", "usvcosim", "run", str(SCENARIO), "--out", str(tmp_path),
                           "--quiet", "--no-plots", "--set", 'deployment.processes="shared"'], capture_output=True,
                          text=True, timeout=RUN_TIMEOUT_S, cwd=ROOT, env=env)
    assert proc.returncode == 1 and "plant@frigg" in proc.stderr
    s = summary(tmp_path)
    assert s["failure"]["service"] == "plant@frigg" and "injected fault at step 300" in s["failure"]["reason"]
    members = {"plant@odin", "plant@frigg", "controller@odin", "controller@frigg"}
    assert len({s["services"][m]["pid"] for m in members}) == 1  # they did share a process
    assert {m: s["services"][m]["state"] for m in members} == {
        m: "failed" if m == "plant@frigg" else "stopped" for m in members}
    assert 200 <= len(read_timeseries(tmp_path / "timeseries.csv")["t_s"]) <= 301
    assert no_service_left(s["run_id"])


def test_killing_a_shared_process_names_a_service_of_it_and_who_else_it_served(tmp_path):
    out = tmp_path / "out"
    proc, info = _start_long_run(out, "--set", 'deployment.processes="per-vessel"')
    try:
        _wait_rows(proc, out, 200)
        [pid] = service_pids(info["run_id"], "controller@odin")
        assert service_pids(info["run_id"], "plant@odin") == [pid]
        os.kill(pid, signal.SIGKILL)
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1
    f = summary(out)["failure"]
    assert f["service"] in ("controller@odin", "plant@odin"), f
    assert "the process of controller@odin, plant@odin" in f["reason"], f
    assert no_service_left(info["run_id"])


def test_a_service_that_fails_at_start_is_named(tmp_path):
    env = dict(os.environ, USVCOSIM_FAULTS="controller@frigg:fail_build")
    proc = subprocess.run([sys.executable, "-m", "usvcosim", "run", str(SCENARIO), "--out", str(tmp_path), "--quiet",
                           "--no-plots"], capture_output=True, text=True, timeout=RUN_TIMEOUT_S, cwd=ROOT, env=env)
    assert proc.returncode == 1
    s = summary(tmp_path)
    assert s["failure"]["service"] == "controller@frigg" and "cannot be built" in s["failure"]["reason"]


def test_a_plant_parameter_the_fmu_refuses_fails_before_anything_starts(tmp_path):
    proc = run(tmp_path / "out", "--set", "plant.parameters.internal_step=0.05")
    assert proc.returncode == 2 and "internal_step must be in" in proc.stderr
    assert not (tmp_path / "out" / "logs").exists()


def test_realtime_run_is_paced_and_measured(tmp_path):
    proc = run(tmp_path, "--mode", "realtime", "--no-plots", "--set", "simulation.real_time_factor=10",
               "--set", "simulation.duration_s=20")
    assert proc.returncode == 0, proc.stderr
    s = summary(tmp_path)
    assert s["mode"] == "realtime" and s["completed"] and s["steps"] == 200
    assert 7.0 < s["real_time_factor"] < 10.5  # paced, not free-running (lockstep here is ~40x)
    t = s["timing"]
    assert t["tick_jitter_p99_ms"] is not None
    # realtime_priority auto: the loop's services under SCHED_FIFO where this host allows it, the
    # recorder (an observer) never; idle_poll auto likewise; what each process reported of itself
    # (and, under SCHED_FIFO, Zenoh's threads one above the loop's steps)
    loop = "SCHED_FIFO 20" if priority.allowed(priority.AUTO_PRIORITY) else "normal"
    loop += ", receivers 21" if priority.allowed(priority.AUTO_PRIORITY + 1) else ""
    loop += ", idle polling" if os.access(priority.CPU_LATENCY, os.W_OK) else ""
    assert {n: v["scheduling"] for n, v in s["services"].items()} == {
        n: "normal" if n == "recorder" else loop for n in s["services"]}
    d = read_timeseries(tmp_path / "timeseries.csv")
    assert len(d["t_s"]) == 200 and d["odin_surge_mps"][-1] > 3.0
    # step 0 waits for every route (as in lockstep): no row starts empty, the first state is recorded
    for v in ("odin", "frigg"):
        assert not np.isnan(d[f"{v}_north_m"]).any() and not np.isnan(d[f"{v}_throttle"]).any(), v


def test_services_end_and_files_stay_readable_when_the_runner_is_killed(tmp_path):
    out = tmp_path / "out"
    proc, info = _start_long_run(out)
    try:
        _wait_rows(proc, out, 200)
        proc.kill()  # SIGKILL: no orderly stop, the router dies with the runner
        proc.wait(timeout=10)
        deadline = time.monotonic() + 15
        while not no_service_left(info["run_id"]):
            assert time.monotonic() < deadline, "services outlived the runner"
            time.sleep(0.1)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert len(read_timeseries(out / "timeseries.csv")["t_s"]) >= 200
    from mcap.reader import make_reader

    with open(out / "recording.mcap", "rb") as f:  # finalised by the recorder on its way out
        assert sum(1 for _ in make_reader(f).iter_messages()) > 200
