"""examples/colav_participant.py, a COLAV method that uses only zenoh and json (no usvcosim import), takes
colav's place in a run of the default scenario with its credentials: the run completes, the formation
turns for the ferry on the participant's decisions and touches nothing."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

from usvcosim.services.results.recording import read_messages

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "colav_participant.py"


def test_the_example_imports_only_zenoh_and_the_standard_library():
    tree = ast.parse(EXAMPLE.read_text())
    names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {(n.module or "").split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert names - set(sys.stdlib_module_names) - {"__future__"} == {"zenoh"}


def test_an_outside_colav_participant_completes_a_run(tmp_path):
    out = tmp_path / "run"
    runner = subprocess.Popen([sys.executable, "-m", "usvcosim", "run", str(ROOT / "scenarios" / "default.toml"),
                               "--out", str(out), "--quiet", "--no-plots", "--external", "colav",
                               "--set", "simulation.duration_s=250"], cwd=ROOT,  # the ferry met (74-132 s) and past
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        participant = subprocess.run([sys.executable, str(EXAMPLE), str(out / "run.json")], cwd=tmp_path,
                                     capture_output=True, text=True, timeout=300)
        _, err = runner.communicate(timeout=120)
    finally:
        if runner.poll() is None:
            runner.kill()
    assert participant.returncode == 0, participant.stderr
    assert runner.returncode == 0, err
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"] and not s["collision"] and s["services"]["colav"]["state"] == "stopped"
    decisions = [json.loads(m.data) for ch, m in read_messages(out / "recording.mcap") if ch.topic.endswith("/colav")]
    assert len(decisions) == s["steps"]
    avoiding = [d for d in decisions if d["ca_mode"]]
    assert avoiding and {d["obstacle"] for d in avoiding} >= {"ferry"}
    assert {d["turn"] for d in avoiding} == {"starboard"}
    assert s["obstacles"]["ferry"]["min_clearance_m"] > 0.0
