"""Hardware-in-the-loop hook: `usvcosim run --external controller@odin` leaves Odin's controller to
an outside participant, which joins with the credentials the runner wrote for it. Here that
participant is an independent Zenoh client that knows only the published JSON Schemas and the
documented key scheme (tests/hil.py) - not the project's Python models - as a C++ rig would."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import uuid

import pytest
from hil import ROOT, ExternalController, start_run


@pytest.mark.parametrize("processes", ["per-service", "shared"])
def test_an_external_json_schema_client_replaces_a_controller(tmp_path, processes):
    """`shared`: every other service in one process, so the rig's link is the only bus hop of the loop
    (the study a HIL delay experiment wants); the external controller is in no group."""
    out = tmp_path / "run"
    run_id = f"hil-{uuid.uuid4().hex[:8]}"
    runner, info = start_run(out, run_id, "--set", "simulation.duration_s=20",
                             "--set", f'deployment.processes="{processes}"')
    try:
        assert info["run_id"] == run_id and info["external"] == ["controller@odin"]
        cred_file = info["credentials"]["controller@odin"]
        assert stat.S_IMODE(os.stat(cred_file).st_mode) == 0o600  # only its owner can read the password
        client = ExternalController(info)
        client.serve()
        _, err = runner.communicate(timeout=60)
    finally:
        if runner.poll() is None:
            runner.kill()
    assert runner.returncode == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] and summary["services"]["controller@odin"]["external"] is True
    assert summary["services"]["controller@odin"]["steps"] == 200
    if processes == "shared":
        assert summary["services"]["plant@odin"]["pid"] == summary["services"]["controller@frigg"]["pid"]
    rows = (out / "timeseries.csv").read_text().splitlines()
    header_row = rows[0].split(",")
    odin_throttle = header_row.index("odin_throttle")
    frigg_throttle = header_row.index("frigg_throttle")
    assert all(r.split(",")[odin_throttle] == "0.625" for r in rows[1:])  # the external commands were applied
    assert len({r.split(",")[frigg_throttle] for r in rows[1:]}) > 10  # Frigg keeps its own autopilot


def test_the_readme_service_command_joins_with_the_external_credential_file(tmp_path):
    """README, "Hardware in the loop": `usvcosim service controller@odin --connect ... --credentials
    <out>/credentials/controller.odin.json` is the controller run by hand from the file the runner wrote
    for the external participant (it also names the instance, endpoint and mode, which the session must
    not hand to Zenoh's usrpwd: that was a traceback). Same cores, same lockstep: the run's timeseries
    equals an ordinary in-process run's byte for byte."""
    out = tmp_path / "run"
    run_id = f"hil-{uuid.uuid4().hex[:8]}"
    runner, info = start_run(out, run_id, "--set", "simulation.duration_s=20")
    try:
        cred_file = info["credentials"]["controller@odin"]
        broken = tmp_path / "broken.json"
        broken.write_text('{"instance": "controller@odin"}')
        service = [sys.executable, "-m", "usvcosim", "service", "controller@odin", "--connect", info["endpoint"],
                   "--run", run_id, "--scenario", str(out / "scenario.json"), "--out", str(out)]
        bad = subprocess.run([*service, "--credentials", str(broken)], capture_output=True, text=True, timeout=60)
        assert bad.returncode == 2 and "Traceback" not in bad.stderr, bad.stderr
        assert 'a "user" and a "password"' in bad.stderr, bad.stderr
        by_hand = subprocess.run([*service, "--credentials", cred_file], capture_output=True, text=True, timeout=120)
        _, err = runner.communicate(timeout=60)
    finally:
        if runner.poll() is None:
            runner.kill()
    assert by_hand.returncode == 0 and "Traceback" not in by_hand.stderr, by_hand.stderr
    assert runner.returncode == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] and summary["services"]["controller@odin"]["external"] is True
    ordinary = subprocess.run([sys.executable, "-m", "usvcosim", "run", str(ROOT / "scenarios" / "autopilot-step.toml"),
                               "--out", str(tmp_path / "ordinary"), "--quiet", "--no-plots", "--in-process",
                               "--set", "simulation.duration_s=20"], capture_output=True, text=True, timeout=120)
    assert ordinary.returncode == 0, ordinary.stderr
    assert (out / "timeseries.csv").read_bytes() == (tmp_path / "ordinary" / "timeseries.csv").read_bytes()


def test_a_participant_started_with_another_scenario_is_refused_by_name(tmp_path):
    """The runner with a --set the hand-started controller does not have (its file's yaw-rate limit):
    the two would compute with different settings and the summary say the runner's. The runner
    stops the run before step 1 naming the participant (each status carries its scenario's digest)."""
    out = tmp_path / "run"
    run_id = f"hil-{uuid.uuid4().hex[:8]}"
    runner, info = start_run(out, run_id, "--set", "simulation.duration_s=20",
                             "--set", "controller.yaw_rate_limit_rps=0.07")
    try:
        service = subprocess.run([sys.executable, "-m", "usvcosim", "service", "controller@odin", "--connect",
                                  info["endpoint"], "--run", run_id, "--scenario",
                                  str(ROOT / "scenarios" / "autopilot-step.toml"), "--out", str(out),
                                  "--credentials", info["credentials"]["controller@odin"]],
                                 capture_output=True, text=True, timeout=120)
        _, err = runner.communicate(timeout=60)
    finally:
        if runner.poll() is None:
            runner.kill()
    assert runner.returncode == 1 and "Traceback" not in err + service.stderr, err
    assert service.returncode == 1 and "another scenario than the runner's" in service.stderr, service.stderr
    failure = json.loads((out / "summary.json").read_text())["failure"]
    assert failure["service"] == "controller@odin" and "another scenario than the runner's" in failure["reason"]
    assert "give every participant the same scenario" in err
