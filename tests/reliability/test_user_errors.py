"""A user's mistake is a message and exit 2, before anything starts, never a traceback; what a run
writes stays where it belongs (issue: names, ids, FMUs, output folders, endpoints)."""

from __future__ import annotations

import json
import os
import re
import resource
import shutil
import socket
import subprocess
import sys
import time
import tomllib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from commands import nothing_started, refused, usvcosim

from usvcosim.services.runtime.session import free_port

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "autopilot-step.toml"
SHORT = ("--set", "simulation.duration_s=2")



@pytest.mark.parametrize("assignment, named", [
    ("=1", "<empty>: not a key path"),
    ("..=1", "..: not a key path"),
    ("vessels[x].east_m=1", "vessels[x].east_m: not a key path"),
    ("simulation.duration_s", "expected key=value"),
    ("vessels[7].east_m=1", "vessels[7].east_m: no such key path"),
])
def test_bad_overrides_are_named(tmp_path, assignment, named):
    refused(usvcosim("run", str(SCENARIO), "--out", str(tmp_path / "o"), "--set", assignment), named)
    refused(usvcosim("validate", str(SCENARIO), "--set", assignment), named)
    nothing_started(tmp_path / "o")


def test_a_run_shorter_than_one_step_is_refused(tmp_path):
    refused(usvcosim("run", str(SCENARIO), "--out", str(tmp_path / "o"), "--set", "simulation.step_s=0.5",
                     "--set", "simulation.duration_s=0.2"), "shorter than one step")


@pytest.mark.parametrize("speed, warned", [
    ("5.0", None),
    ("1.0", "mission.speed_mps = 1.0: the jets hold 1.27-9.18 m/s"),
    ("1.3", "the vessel on the inside, formation.cross_track_offset_m = 20.0 off the path, would sail 1.09 m/s"),
    ("8.5", "the vessel on the outside, formation.cross_track_offset_m = 20.0 off the path, would sail 9.86 m/s"),
])
def test_a_mission_speed_the_vessels_cannot_sail_is_a_warning_not_an_error(speed, warned):
    proc = usvcosim("validate", str(ROOT / "scenarios" / "default.toml"), "--set", f"mission.speed_mps={speed}")
    assert proc.returncode == 0, proc.stderr
    assert ("usvcosim: warning:" in proc.stderr) is (warned is not None)
    assert warned is None or warned in proc.stderr


def test_vessels_that_start_with_their_hulls_overlapping_are_refused(tmp_path):
    """Both at the origin ran, and its summary reported the hulls' contact at 0 s; a start nothing of
    which means anything is a user's mistake, named by its key path."""
    same = ["--set", "vessels[1].north_m=14.142135623730951", "--set", "vessels[1].east_m=-10"]
    route = str(ROOT / "scenarios" / "formation-route.toml")
    refused(usvcosim("run", route, "--out", str(tmp_path / "o"), *same),
            "vessels[1]: frigg starts 4.1 m from odin, their hulls overlap")
    nothing_started(tmp_path / "o")
    in_line = ["--set", "vessels[0].north_m=0", "--set", "vessels[0].east_m=0", "--set", "vessels[1].north_m=-40",
               "--set", "vessels[1].east_m=-40"]  # one behind the other on the first leg (45 deg)
    proc = usvcosim("validate", route, *in_line)
    assert proc.returncode == 0 and "warning: vessels: some start in line along the first leg" in proc.stderr
    assert "it will swap them" not in proc.stderr, proc.stderr


def test_obstacles_without_a_mission_are_a_warning_that_nothing_avoids_them():
    """COLAV steers the formation's path: without a [mission] there is none, and a run with obstacles
    only measures how close they come (a user expecting avoidance got a collision and no word why)."""
    plain = usvcosim("validate", str(SCENARIO))
    assert plain.returncode == 0 and "warning" not in plain.stderr, plain.stderr
    proc = usvcosim("validate", str(SCENARIO), "--set",
                    'obstacles=[{name="t0", north_m=300.0, east_m=-20.0, course_deg=180.0, speed_mps=3.0}]')
    assert proc.returncode == 0 and "usvcosim: warning: obstacles: without a [mission] no COLAV" in proc.stderr


@pytest.mark.parametrize(("sets", "named"), [
    (['obstacles[0].name="odin"'], "obstacles[0].name: 'odin' is a vessel's name"),
    (['obstacles[0].name="buoy"'], "obstacles[1].name: 'buoy' is obstacles[0]'s name already"),
    (['colav.placement="per-vessel"', 'formation.placement="central"'],
     "colav.placement: 'per-vessel' needs formation.placement 'per-vessel'"),
    (['vessels[1].plan=[{at_s=0.0, heading_deg=0.0, speed_mps=1.0}]'], "vessels[1].plan: frigg has a plan"),
])
def test_a_check_across_sections_names_the_key_to_change(sets, named):
    """Each starts with the key path to edit, as a field's own error does (they said `<root>: ...`)."""
    proc = usvcosim("validate", str(ROOT / "scenarios" / "default.toml"), *[a for x in sets for a in ("--set", x)])
    refused(proc, f"  {named}")
    assert "<root>" not in proc.stderr


def test_a_plant_parameter_the_fmu_lacks_is_named_with_the_scenario_file(tmp_path):
    """Checked against the FMU (the kind's prepare), after the file was read: it said 'invalid scenario
    scenario:'."""
    for command in (("run", str(SCENARIO), "--out", str(tmp_path / "o")), ("validate", str(SCENARIO))):
        refused(usvcosim(*command, "--set", "plant.parameters={current_speed=0.5}"),
                f"invalid scenario {SCENARIO}:\n  plant.parameters.current_speed: odin-frigg-3dof has no variable")
    nothing_started(tmp_path / "o")


@pytest.mark.parametrize(("content", "named"), [
    (None, "cannot read it: [Errno 21] Is a directory"),
    ("[1]", "not a scenario: the JSON is not an object"),
    ("{bad", "not valid JSON: Expecting property name"),
])
def test_a_scenario_that_is_not_a_file_of_one_is_refused(tmp_path, content, named):
    """A folder was a traceback (IsADirectoryError)."""
    path = tmp_path / "s.json"
    if content is None:
        path.mkdir()
    else:
        path.write_text(content)
    refused(usvcosim("validate", str(path)), f"invalid scenario {path}:", named)


def test_a_run_is_rerun_from_its_own_scenario_json(tmp_path):
    """`usvcosim run DIR/scenario.json` runs the scenario that run ran (every default filled in, the
    --sets applied), and gets the same rows; it was refused as 'not valid TOML'."""
    first, again = tmp_path / "first", tmp_path / "again"
    ok = usvcosim("run", str(SCENARIO), "--out", str(first), "--quiet", "--no-plots", "--in-process",
                  "--set", "simulation.duration_s=20", "--set", "vessels[0].east_m=-30")
    assert ok.returncode == 0, ok.stderr
    ok = usvcosim("run", str(first / "scenario.json"), "--out", str(again), "--quiet", "--no-plots", "--in-process")
    assert ok.returncode == 0, ok.stderr
    assert (again / "timeseries.csv").read_bytes() == (first / "timeseries.csv").read_bytes()
    assert (again / "scenario.json").read_bytes() == (first / "scenario.json").read_bytes()


def test_a_campaign_or_study_out_that_is_a_file_is_refused(tmp_path):
    """As a run's --out is (it was a NotADirectoryError traceback)."""
    afile = tmp_path / "afile"
    afile.write_text("mine")
    for out in (afile, afile / "below"):
        refused(usvcosim("campaign", "thesis", "--out", str(out)), f"--out {out}: {afile} is a file")
        refused(usvcosim("study", "latency", str(SCENARIO), "--delays", "0", "--out", str(out)),
                f"--out {out}: {afile} is a file")
    assert afile.read_text() == "mine"


def test_a_relative_plant_fmu_given_with_set_is_relative_to_the_working_folder(tmp_path, base_fmu):
    """Typed on the command line, a path is the shell's: it was looked for beside the scenario file
    ("no such file .../scenarios/my.fmu"). One in the scenario file stays relative to that file, and a
    campaign's own settings to the campaign file (the same rule, contracts.scenario_file.fmu_relative_to)."""
    shutil.copy(base_fmu, tmp_path / "my.fmu")
    ok = usvcosim("run", str(SCENARIO), "--out", str(tmp_path / "mine"), "--quiet", "--no-plots", "--in-process",
                  "--set", 'plant.fmu="my.fmu"', *SHORT, cwd=tmp_path)
    assert ok.returncode == 0, ok.stderr
    assert json.loads((tmp_path / "mine" / "scenario.json").read_text())["plant"]["fmu"] == str(tmp_path / "my.fmu")
    ok = usvcosim("run", str(SCENARIO), "--out", str(tmp_path / "built-in"), "--quiet", "--no-plots", "--in-process",
                  *SHORT, cwd=tmp_path)
    assert ok.returncode == 0, ok.stderr
    rows = [(tmp_path / run / "timeseries.csv").read_bytes() for run in ("mine", "built-in")]
    assert rows[0] == rows[1]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    refused(usvcosim("validate", str(SCENARIO), "--set", 'plant.fmu="my.fmu"', cwd=elsewhere),
            f"plant.fmu: no such file {elsewhere / 'my.fmu'}")


@pytest.mark.parametrize(("duration", "steps", "ran"), [("1.05", 10, "1 s"), ("1.06", 11, "1.1 s")])
def test_a_duration_of_no_whole_number_of_steps_is_warned_of(duration, steps, ran):
    """It runs the nearest whole number of steps: less or more time than asked, said nowhere before."""
    proc = usvcosim("validate", str(SCENARIO), "--set", f"simulation.duration_s={duration}")
    assert proc.returncode == 0, proc.stderr
    assert (f"usvcosim: warning: simulation.duration_s = {duration} is no whole number of steps of 0.1 s: the run "
            f"takes {steps} steps, {ran}") in proc.stderr
    assert "warning" not in usvcosim("validate", str(SCENARIO), "--set", "simulation.duration_s=0.3").stderr


@pytest.mark.parametrize(("obstacle", "named"), [
    ("north_m=0.0, east_m=0.0, radius_m=5.0", "rock starts touching the sweep between odin and frigg"),
    ("north_m=14.0, east_m=-14.0, radius_m=1.0", "rock starts touching odin"),
])
def test_an_obstacle_that_starts_touching_the_formation_is_refused(tmp_path, obstacle, named):
    """A contact at t = 0 whatever COLAV does: such a run ran and reported its collision at 0.0 s."""
    rock = f'obstacles=[{{name="rock", {obstacle}, course_deg=0.0, speed_mps=0.0}}]'
    default = str(ROOT / "scenarios" / "default.toml")
    refused(usvcosim("run", default, "--out", str(tmp_path / "o"), "--set", rock), f"obstacles[0]: {named}")
    nothing_started(tmp_path / "o")
    clear = 'obstacles=[{name="rock", north_m=100.0, east_m=0.0, course_deg=0.0, speed_mps=0.0, radius_m=5.0}]'
    assert usvcosim("validate", default, "--set", clear).returncode == 0


def test_a_live_view_of_a_lockstep_run_is_warned_of():
    """It finishes before a viewer connects (the autopilot scenario in 0.02 s in-process) and shows at
    most output.live_rate_hz frames a second: said before, with what to do instead."""
    live = ("--set", "output.live=true")
    lockstep = usvcosim("validate", str(SCENARIO), *live)
    assert lockstep.returncode == 0, lockstep.stderr
    assert "usvcosim: warning: output.live: a lockstep run does not wait for a viewer" in lockstep.stderr
    assert "--mode realtime to watch it" in lockstep.stderr
    realtime = usvcosim("validate", str(SCENARIO), *live, "--set", 'simulation.mode="realtime"')
    assert realtime.returncode == 0 and "warning" not in realtime.stderr, realtime.stderr


def test_a_manoeuvre_that_does_nothing_is_refused_and_one_after_the_end_warned_of():
    """`{at_s = 10.0}` changed neither course nor speed and was taken silently; one timed after the run's
    end never happens."""
    default = str(ROOT / "scenarios" / "default.toml")
    refused(usvcosim("validate", default, "--set", "obstacles[0].manoeuvres=[{at_s=10.0}]"),
            "obstacles[0].manoeuvres[0]: Value error, a manoeuvre changes course_deg, speed_mps or both")
    late = usvcosim("validate", default, "--set",
                    "obstacles[0].manoeuvres=[{at_s=10000.0, course_deg=90.0}, {at_s=10.0, speed_mps=2.0}]")
    assert late.returncode == 0, late.stderr
    assert ("usvcosim: warning: obstacles[0].manoeuvres[0].at_s = 10000 is after the run's end (700 s): it never "
            "happens") in late.stderr
    assert "manoeuvres[1]" not in late.stderr


def test_a_step_too_long_for_the_autopilot_is_refused_naming_the_loop(tmp_path):
    """Forward Euler of the yaw-rate reference model (4.14) with omega = 2 rad/s diverges from h = 1 s."""
    refused(usvcosim("run", str(SCENARIO), "--out", str(tmp_path / "o"), "--set", "simulation.step_s=1.0"),
            "simulation.step_s: 1.0 makes the discrete autopilot unstable")
    refused(usvcosim("validate", str(SCENARIO), "--set", "controller.yaw_rate_ref.omega_rps=40"),
            "controller.yaw_rate_ref needs step_s < 0.05")
    nothing_started(tmp_path / "o")


@pytest.mark.parametrize("run_id, why", [("-x", "run id '-x'"), ("a/b", "run id 'a/b'"), ("a b", "run id 'a b'")])
def test_bad_run_ids_are_refused_before_anything_starts(tmp_path, run_id, why):
    t0 = time.monotonic()
    proc = usvcosim("run", str(SCENARIO), "--out", str(tmp_path / "o"), f"--run-id={run_id}", *SHORT)
    refused(proc, why)
    assert time.monotonic() - t0 < 10.0  # refused at once, not after the services timed out (11.5 s before)
    nothing_started(tmp_path / "o")


@pytest.mark.parametrize("name", ["#1 give way", "/x/y", "../../../x", "-rf"])
def test_any_scenario_name_runs_into_runs_under_a_safe_folder_name(tmp_path, name):
    doc = SCENARIO.read_text().replace('name = "autopilot-step"', f"name = {json.dumps(name)}")
    scenario = tmp_path / "s.toml"
    scenario.write_text(doc)
    work = tmp_path / "work"
    work.mkdir()
    proc = usvcosim("run", str(scenario), "--quiet", "--no-plots", "--in-process", *SHORT, cwd=work)
    assert proc.returncode == 0, proc.stderr
    [made] = list((work / "runs").iterdir())
    assert re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_-]*", made.name) and (made / "summary.json").exists()
    assert json.loads((made / "summary.json").read_text())["scenario"] == name
    assert sorted(p.name for p in work.iterdir()) == ["runs"]  # nothing written beside runs/


def test_connect_to_a_bad_or_dead_endpoint_fails_fast_naming_it(tmp_path):
    refused(usvcosim("run", str(SCENARIO), "--out", str(tmp_path / "a"), "--connect", "foo"), "'foo' is not a Zenoh")
    dead = f"tcp/127.0.0.1:{free_port()}"
    t0 = time.monotonic()
    refused(usvcosim("run", str(SCENARIO), "--out", str(tmp_path / "b"), "--connect", dead), dead)
    assert time.monotonic() - t0 < 15.0  # not 71 s, and not blaming a service
    nothing_started(tmp_path / "b")


@pytest.mark.parametrize("mode", ["distributed", "in-process"])
def test_a_live_port_in_use_is_refused_before_anything_starts(tmp_path, mode):
    """Taken, the run started and its live service failed at step 0 (exit 1); in-process, a traceback."""
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        extra = ("--in-process",) if mode == "in-process" else ()
        proc = usvcosim("run", str(SCENARIO), "--out", str(tmp_path / "a"), "--live-port", str(port), *SHORT, *extra)
        refused(proc, f"output.live_port: 127.0.0.1:{port} is in use")
        assert not (tmp_path / "a").exists()
        refused(usvcosim("validate", str(SCENARIO), "--set", "output.live=true", "--set", f"output.live_port={port}"),
                "is in use")


def test_a_core_that_cannot_be_built_in_process_stops_the_run_with_its_name(tmp_path):
    """The port taken after the checks (another program was quicker): the in-process run names the live
    service and ends with exit 1, as a service process that cannot build its core does; it was a traceback."""
    from usvcosim.contracts.scenario_file import load_scenario
    from usvcosim.services.runtime.preflight import plan
    from usvcosim.services.runtime.runner import execute

    port = free_port()
    sc = load_scenario(SCENARIO, [*SHORT[1::2], "output.live=true", f"output.live_port={port}"])
    p = plan(sc, tmp_path / "a", in_process=True, observer_processes=False)
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", port))
        taken.listen()
        result = execute(p, plots=False)
    assert result.exit_code == 1 and not result.summary.completed
    assert result.summary.failure.service == "live" and "in use" in result.summary.failure.reason, result.summary


def test_a_run_id_already_going_on_at_a_shared_router_is_refused(tmp_path):
    """Two runs of one id on a router they share (compose's default id is compose-run) would take each
    other's ticks and states; the second is refused before anything starts, the first goes on."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = subprocess.Popen([sys.executable, str(Path(__file__).with_name("zenoh_router.py")), endpoint],
                              stdout=subprocess.PIPE, text=True)
    first = None
    try:
        assert router.stdout is not None and router.stdout.readline().strip() == "up"
        first = subprocess.Popen([sys.executable, "-m", "usvcosim", "run", str(SCENARIO), "--out", str(tmp_path / "a"),
                                  "--quiet", "--no-plots", "--connect", endpoint, "--run-id", "shared-1", "--set",
                                  "simulation.duration_s=100000"], cwd=ROOT, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 60
        while not (tmp_path / "a" / "timeseries.csv").exists():  # its services are up: its token is
            assert first.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        refused(usvcosim("run", str(SCENARIO), "--out", str(tmp_path / "b"), "--connect", endpoint,
                         "--run-id", "shared-1"), "--run-id shared-1: a run of that id is going on")
        nothing_started(tmp_path / "b")
        assert first.poll() is None
        ok = usvcosim("run", str(SCENARIO), "--out", str(tmp_path / "c"), "--connect", endpoint, "--run-id",
                      "shared-2", "--quiet", "--no-plots", *SHORT)
        assert ok.returncode == 0, ok.stderr
    finally:
        for proc in (first, router):
            if proc is not None and proc.poll() is None:
                proc.kill()


def test_a_service_by_hand_with_a_bad_name_or_endpoint_is_a_message(tmp_path):
    refused(usvcosim("service", "nosuch", "--connect", "tcp/127.0.0.1:1", "--run", "r1", "--scenario", str(SCENARIO)),
            "'nosuch' is not a service of this scenario")
    refused(usvcosim("service", "plant@odin", "--connect", "bar", "--run", "r1", "--scenario", str(SCENARIO)),
            "'bar' is not a Zenoh endpoint")


def test_no_router_at_the_endpoint_is_waited_for_then_a_message(tmp_path):
    """Nothing listens at --connect: the runner and a service by hand wait a few seconds (compose starts
    the router's container with theirs, not ready), then say so: the runner exit 2 before anything
    starts, the service exit 1 in its log (it was a ZError traceback)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with ThreadPoolExecutor(2) as pool:  # at once: each waits out its 5 s
        runner, service = pool.map(lambda args: usvcosim(*args), [
            ("run", str(SCENARIO), "--out", str(tmp_path / "o"), "--connect", endpoint),
            ("service", "plant@odin", "--connect", endpoint, "--run", "r1", "--scenario", str(SCENARIO), "--out",
             str(tmp_path / "s"))])
    refused(runner, f"--connect: no Zenoh router answers at {endpoint} within 5 s (Connection refused)")
    assert f"usvcosim: waiting for the Zenoh router at {endpoint}" in runner.stderr
    nothing_started(tmp_path / "o")
    proc = service
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert f"no Zenoh router answers at {endpoint} within 5 s (Connection refused): nothing was started" in proc.stderr


def test_services_by_hand_that_cannot_share_a_process_are_a_message(tmp_path):
    by_hand = ("--connect", "tcp/127.0.0.1:1", "--run", "r1", "--scenario", str(SCENARIO))
    refused(usvcosim("service", "plant@odin", "recorder", *by_hand), "recorder is an observer")
    refused(usvcosim("service", "plant@odin", "plant@odin", *by_hand), "plant@odin named twice")
    refused(usvcosim("service", "plant@odin", "controller@odin", *by_hand, "--listen=tcp/127.0.0.1:0"),
            "--listen: 1 value(s) for 2 service(s)")


def test_validate_says_which_services_share_a_process():
    proc = usvcosim("validate", str(SCENARIO), "--set", 'deployment.processes="per-vessel"')
    assert proc.returncode == 0, proc.stderr
    assert ("3 service processes distributed (per-vessel); one process each for [controller@odin + plant@odin], "
            "[controller@frigg + plant@frigg]") in proc.stdout
    default = usvcosim("validate", str(ROOT / "scenarios" / "default.toml"))
    assert default.returncode == 0, default.stderr
    assert ("2 service processes distributed (auto: shared); one process each for [traffic + colav + "
            "controller@odin + controller@frigg + plant@odin + plant@frigg]") in default.stdout


def without_sys_nice(*args: str) -> subprocess.CompletedProcess:
    """usvcosim on a host that does not allow SCHED_FIFO: CAP_SYS_NICE dropped (setpriv), `ulimit -r` 0."""
    return subprocess.run(["setpriv", "--bounding-set", "-sys_nice", sys.executable, "-m", "usvcosim", *args],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)


needs_setpriv = pytest.mark.skipif(
    shutil.which("setpriv") is None or os.geteuid() != 0 or resource.getrlimit(resource.RLIMIT_RTPRIO)[0] != 0,
    reason="needs root, setpriv and `ulimit -r` 0 to make a host that does not allow SCHED_FIFO")
REALTIME = ("--set", 'simulation.mode="realtime"', "--set", "simulation.real_time_factor=10", *SHORT)


@needs_setpriv
def test_a_realtime_priority_the_host_does_not_allow_is_refused_and_auto_falls_back(tmp_path):
    asked = ("--set", "deployment.realtime_priority=35")
    why = "deployment.realtime_priority = 35: this host does not allow SCHED_FIFO"
    refused(without_sys_nice("run", str(SCENARIO), "--out", str(tmp_path / "o"), *REALTIME, *asked), why)
    refused(without_sys_nice("validate", str(SCENARIO), *REALTIME, *asked), why)
    nothing_started(tmp_path / "o")
    # a service started by hand on such a host (a HIL participant) says so before it connects
    doc = tomllib.loads(SCENARIO.read_text())
    doc["simulation"]["mode"] = "realtime"
    doc.setdefault("deployment", {})["realtime_priority"] = 35
    scenario = tmp_path / "rt.json"
    scenario.write_text(json.dumps(doc))
    refused(without_sys_nice("service", "plant@odin", "--connect", "tcp/127.0.0.1:1", "--run", "r1",
                             "--scenario", str(scenario)), "deployment.realtime_priority = 35: this host refused")
    # auto: normal scheduling, said by validate and by every service of the run
    said = without_sys_nice("validate", str(SCENARIO), *REALTIME)
    assert said.returncode == 0 and "realtime: normal scheduling (realtime_priority auto: this host does not " \
        "allow SCHED_FIFO)" in said.stdout, said
    ran = without_sys_nice("run", str(SCENARIO), "--out", str(tmp_path / "a"), *REALTIME, "--no-plots", "--quiet")
    assert ran.returncode == 0, ran.stderr
    services = json.loads((tmp_path / "a" / "summary.json").read_text())["services"]
    assert {v["scheduling"].split(",")[0] for v in services.values()} == {"normal"}, services  # idle polling aside


@pytest.mark.parametrize("groups, named", [
    ('[["plant@odin", "recorder"]]', "deployment.groups[0]: recorder is an observer"),
    ('[["plant@odin"], ["plant@odin"]]', "deployment.groups[1]: plant@odin is in deployment.groups[0] already"),
    ('[["plant@odin", "nosuch"]]', "deployment.groups[0]: 'nosuch' is not a service of this scenario"),
])
def test_process_groups_that_cannot_be_are_refused_before_anything_starts(tmp_path, groups, named):
    refused(usvcosim("run", str(SCENARIO), "--out", str(tmp_path / "o"), "--set", f"deployment.groups={groups}",
                     *SHORT), named)
    refused(usvcosim("validate", str(SCENARIO), "--set", f"deployment.groups={groups}"), named)
    nothing_started(tmp_path / "o")
    refused(usvcosim("run", str(SCENARIO), "--out", str(tmp_path / "o"), "--set", "deployment.processes=one"),
            "deployment.processes")


def test_an_output_path_under_a_file_is_refused(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    refused(usvcosim("run", str(SCENARIO), "--out", str(blocker / "run"), *SHORT), "is a file")
    refused(usvcosim("run", str(SCENARIO), "--out", "/proc/usvcosim-run", *SHORT), "/proc/usvcosim-run")


def test_a_non_empty_output_folder_is_kept_unless_overwrite_which_clears_it(tmp_path):
    out = tmp_path / "run"
    assert usvcosim("run", str(SCENARIO), "--out", str(out), "--quiet", "--in-process", *SHORT).returncode == 0
    (out / "plots" / "stale.png").write_bytes(b"old")
    refused(usvcosim("run", str(SCENARIO), "--out", str(out), "--quiet", *SHORT), "not empty", "--overwrite")
    assert (out / "plots" / "stale.png").exists()  # nothing lost
    proc = usvcosim("run", str(SCENARIO), "--out", str(out), "--quiet", "--no-plots", "--overwrite", "--in-process",
                    *SHORT)
    assert proc.returncode == 0, proc.stderr
    assert not (out / "plots").exists() and (out / "summary.json").exists()  # old plots gone with the old run
    other = tmp_path / "notes"
    other.mkdir()
    (other / "thesis.tex").write_text("precious")
    refused(usvcosim("run", str(SCENARIO), "--out", str(other), "--overwrite", *SHORT), "holds no usvcosim run")
    assert (other / "thesis.tex").read_text() == "precious"


@pytest.mark.parametrize("other", [("--in-process",), ("--connect", "tcp/127.0.0.1:7447")])
def test_netns_with_a_way_of_running_it_cannot_take_is_refused(tmp_path, other):
    """A run on hosts of their own hosts its own routers: it runs neither in one process nor on a router given."""
    out = tmp_path / "o"
    refused(usvcosim("run", "--netns", "--out", str(out), *other), f"--netns (deployment.hosts = \"netns\") cannot "
            f"go with {other[0]}")
    nothing_started(out)
