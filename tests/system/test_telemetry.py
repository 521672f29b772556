"""Timing telemetry as recorded channels (services.channels): per service and step the compute time of
step() and the wait for its inputs, per link every delivered message's latency, per service the clock
offset to the runner, deadline misses as events; and timing.png. Checked against what was injected."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from usvcosim.services.results.recording import read_messages, read_timing

ROOT = Path(__file__).resolve().parents[2]
GIVE_WAY = ROOT / "scenarios" / "thesis" / "give-way.toml"
SLOW_MS, SLOW_AT = 20.0, 30


def run(out: Path, *extra: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usvcosim", "run", str(GIVE_WAY), "--out", str(out), "--quiet",
                           *extra], capture_output=True, text=True, timeout=180, cwd=ROOT, env=env)


def records(path: Path, prefix: str) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {}
    for channel, message in read_messages(path):
        if channel.topic.startswith(prefix):
            out.setdefault(channel.topic, []).append(json.loads(message.data))
    return out


def test_a_step_made_20_ms_slower_shows_in_its_timing_channel_and_as_a_deadline_miss(tmp_path):
    # 10 ms ticks (step 0.1 s at 10x): a 20 ms step cannot be done before the next tick
    env = dict(os.environ, USVCOSIM_FAULTS=f"controller@odin:slow_ms={SLOW_MS:g};controller@odin:slow_at={SLOW_AT}")
    proc = run(tmp_path, "--mode", "realtime", "--set", "simulation.duration_s=6",
               "--set", "simulation.real_time_factor=10", env=env)
    assert proc.returncode == 0, proc.stderr
    mcap = tmp_path / "recording.mcap"
    timing = read_timing(mcap)
    odin = timing.services["controller@odin"]
    at = {round(t / 0.1): c for t, c in zip(odin.t_s, odin.compute_ms, strict=True)}
    assert abs(at[SLOW_AT] - SLOW_MS) <= 5.0, at[SLOW_AT]  # the requirement's tolerance
    others = [c for k, c in at.items() if k != SLOW_AT and k > 0]
    assert sorted(others)[len(others) // 2] < 5.0  # the other steps are not slow (median)
    # the miss event names the slow service at that step
    assert any(round(t / 0.1) == SLOW_AT and "controller@odin" in late for t, late in timing.misses), timing.misses
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["timing"]["deadline_misses"] >= 1
    assert sum(len(late) for _, late in timing.misses) == summary["timing"]["deadline_misses"]
    assert f"usvcosim: realtime: {summary['timing']['deadline_misses']} deadline misses" in proc.stderr, proc.stderr
    # every barrier member times its steps (in realtime a service may skip a tick it was too slow for)
    for service in summary["services"]:
        assert service in timing.services, service
        assert 0 < len(timing.services[service].t_s) <= summary["steps"]
    assert all(w >= 0.0 for st in timing.services.values() for w in st.wait_ms)
    assert (tmp_path / "plots" / "timing.png").stat().st_size > 10_000


def test_lockstep_timing_has_every_step_link_deliveries_and_honest_clock_offsets(tmp_path):
    delay_s = 0.3
    proc = run(tmp_path, "--set", "simulation.duration_s=8", "--set", f"links.radio.delay_s={delay_s}", "--no-plots")
    assert proc.returncode == 0 and "deadline" not in proc.stderr, proc.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    mcap = tmp_path / "recording.mcap"
    timing = read_timing(mcap)
    for service in summary["services"]:  # lockstep runs every step: one record per step, none twice
        assert [round(t / 0.1) for t in timing.services[service].t_s] == list(range(summary["steps"])), service
    # the radio link: each delivery's age is the delay (quantised to the step), from the first step it can be
    radio = records(mcap, "/latency/")
    assert radio, "no link deliveries recorded"
    for topic, rows in radio.items():
        assert topic.endswith("/radio"), topic
        late = [r for r in rows if r["step"] >= round(delay_s / 0.1)]
        assert late and all(abs(r["latency_ms"] - 1000 * delay_s) < 1e-6 for r in late), topic
        assert all(r["step"] - r["stamp"] == round(r["latency_ms"] / 100) for r in rows)
    # one host: the true offset is 0, so every estimate lies within +- rtt / 2 (NTP's bound)
    clocks = records(mcap, "/clock/")
    assert set(clocks) == {f"/clock/{s}" for s in summary["services"]}
    for rows in clocks.values():
        for r in rows:
            assert abs(r["offset_ms"]) <= r["rtt_ms"] / 2 + 1e-3, r
    assert summary["timing"]["clock_probes"] >= 1
    assert summary["timing"]["clock_offset_max_ms"] is not None
