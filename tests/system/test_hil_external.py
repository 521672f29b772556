"""Hardware-in-the-loop hook: `usvcosim run --external controller@odin` leaves Odin's controller to
an outside participant, which joins with the credentials the runner wrote for it. Here that
participant is an independent Zenoh client that knows only the published JSON Schemas and the
documented key scheme (tests/hil.py) - not the project's Python models - as a C++ rig would."""

from __future__ import annotations

import json
import os
import stat
import uuid

import pytest
from hil import ExternalController, start_run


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
