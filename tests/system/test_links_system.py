"""Link emulation over the real runtime: deterministic lockstep delays and losses (equal to
--in-process), and realtime delays measured back on top of the transport."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "thesis" / "give-way.toml"
PER_VESSEL = ["--set", 'formation.placement="per-vessel"', "--set", 'colav.placement="per-vessel"']


def run(out: Path, *extra: str) -> dict:
    proc = subprocess.run([sys.executable, "-m", "usvcosim", "run", str(SCENARIO), "--out", str(out), "--quiet",
                           "--no-plots", *PER_VESSEL, *extra], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    return json.loads((out / "summary.json").read_text())


def test_lockstep_radio_delay_of_one_second_is_exactly_ten_steps(tmp_path):
    s = run(tmp_path, "--set", "simulation.duration_s=60", "--set", "links.radio.delay_s=1.0")
    radio = s["links"]["radio"]
    assert radio["latency_p50_ms"] == 1000.0 and radio["latency_max_ms"] == 1000.0 and radio["dropped"] == 0
    # two controllers and two COLAVs each read the other vessel (and Frigg's COLAV the relayed tracks)
    assert radio["messages"] == 600 * 5 - 5


LOSSY = ["--set", "simulation.duration_s=200", "--set", "links.radio.delay_s=0.5", "--set", "links.radio.jitter_s=0.3",
         "--set", 'links.radio.jitter_distribution="normal"', "--set", "links.radio.loss=0.2",
         "--set", 'links.radio.loss_model="gilbert"', "--set", "links.radio.burst_length=3",
         "--set", "links.actuator.delay_s=0.1", "--set", "links.sensor.delay_s=0.2"]


def test_lockstep_links_are_deterministic_and_equal_in_process(tmp_path):
    dist = run(tmp_path / "dist", *LOSSY)
    inproc = run(tmp_path / "inproc", *LOSSY, "--in-process")
    other_seed = run(tmp_path / "seed1", *LOSSY, "--in-process", "--set", "simulation.seed=1")
    assert (tmp_path / "dist" / "timeseries.csv").read_bytes() == (tmp_path / "inproc" / "timeseries.csv").read_bytes()
    assert dist["links"] == inproc["links"]
    # a vessel's services in one process (in-memory delivery) cross the same emulated links
    grouped = run(tmp_path / "grouped", *LOSSY, "--set", 'deployment.processes="per-vessel"')
    csv = (tmp_path / "inproc" / "timeseries.csv").read_bytes()
    assert (tmp_path / "grouped" / "timeseries.csv").read_bytes() == csv
    assert grouped["links"] == inproc["links"]
    assert dist["links"]["radio"]["dropped"] != other_seed["links"]["radio"]["dropped"]
    assert dist["links"]["radio"]["loss_ratio"] == pytest.approx(0.2, abs=0.05)
    assert dist["links"]["actuator"]["latency_p50_ms"] == 100.0
    assert dist["collision"] is False


def test_a_lossy_link_falls_back_further_than_the_history_window_and_equals_in_process(tmp_path):
    """Loss 0.9 on the radio: runs of lost messages longer than the receivers' history window (delay 0:
    five steps) leave a step with the last message that got through, however old. The gate forgot that
    one with the window: in-process a traceback ("inputs of step 17 missing"), distributed a barrier
    timeout at step 1 naming colav@frigg. Every step now runs, and distributed equals in-process."""
    lossy = ("--set", "simulation.duration_s=60", "--set", "links.radio.loss=0.9")
    inproc = run(tmp_path / "in-process", *lossy, "--in-process")
    dist = run(tmp_path / "dist", *lossy)
    assert inproc["completed"] and inproc["steps"] == 600
    radio = inproc["links"]["radio"]
    assert radio["latency_max_ms"] > 5 * 100.0  # a message older than the window was used
    assert radio["loss_ratio"] == pytest.approx(0.9, abs=0.03)
    rows = [(tmp_path / name / "timeseries.csv").read_bytes() for name in ("dist", "in-process")]
    assert rows[0] == rows[1] and dist["links"] == inproc["links"]


def test_realtime_delay_is_measured_back_and_loss_counted(tmp_path):
    s = run(tmp_path, "--mode", "realtime", "--set", "simulation.real_time_factor=5",
            "--set", "simulation.duration_s=30", "--set", "links.radio.delay_s=0.05", "--set", "links.radio.loss=0.2")
    radio = s["links"]["radio"]
    # what was asked for comes back within 1 ms (p50), on top of the transport's own latency
    assert abs(radio["latency_p50_ms"] - 50.0 - radio["transport_p50_ms"]) < 1.0
    assert radio["transport_p50_ms"] < 20.0
    assert radio["loss_ratio"] == pytest.approx(0.2, abs=0.05) and radio["messages"] > 1000
    assert s["timing"]["tick_jitter_p99_ms"] is not None


def test_realtime_delay_between_services_sharing_a_process_is_held_like_any_other(tmp_path):
    """controller -> plant of one vessel, in one process: handed over in memory, still held for the
    actuator link's delay; the transport measured is the hand-over's."""
    s = run(tmp_path, "--mode", "realtime", "--set", "simulation.real_time_factor=5",
            "--set", "simulation.duration_s=30", "--set", "links.actuator.delay_s=0.05",
            "--set", 'deployment.processes="per-vessel"')
    actuator = s["links"]["actuator"]
    assert abs(actuator["latency_p50_ms"] - 50.0 - actuator["transport_p50_ms"]) < 1.0
    assert actuator["transport_p50_ms"] < 20.0 and actuator["messages"] > 500
    assert len({s["services"][f"{k}@odin"]["pid"] for k in ("plant", "controller", "colav")}) == 1
    # one done per tick for a vessel's three services (StepDone.also), and the clock counts all three:
    # were `also` ignored, every tick would miss four deadlines
    from usvcosim.services.results.recording import read_messages

    dones = [json.loads(m.data) for ch, m in read_messages(tmp_path / "recording.mcap") if ch.topic.endswith("/done")]
    assert {tuple(d["also"]) for d in dones} >= {("controller@odin", "plant@odin"), ("controller@frigg", "plant@frigg")}
    assert s["timing"]["deadline_misses"] < s["steps"]
