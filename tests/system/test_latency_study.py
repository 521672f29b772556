"""`usvcosim study latency` is a campaign (one code path): a sweep of the radio delay, per-vessel
controller and COLAV, its rows in runs.parquet, its figure study.png; the measured link age follows the
requested delay (lockstep: the age of what a step used, in simulated ms)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def test_a_latency_study_is_a_campaign_whose_link_age_follows_the_delay(tmp_path):
    out = tmp_path / "study"
    p = subprocess.run([sys.executable, "-m", "usvcosim", "study", "latency", str(SCENARIOS / "default.toml"),
                        "--link", "radio", "--delays", "0,1.5", "--repeat", "2", "--workers", "2", "--quiet",
                        "--set", "simulation.duration_s=60", "--out", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    rows = sorted(pq.read_table(out / "runs.parquet").to_pylist(), key=lambda r: r["index"])
    assert [(r["param.links.radio.delay_s"], r["seed"]) for r in rows] == [(0.0, 0), (0.0, 1), (1.5, 0), (1.5, 1)]
    assert all(r["completed"] for r in rows)
    assert all(r["steps"] == 600 for r in rows)  # --set reached every run: 60 s of 0.1 s steps
    for r in rows:
        delay_ms = 1000.0 * r["param.links.radio.delay_s"]
        # the age of what a step used: at least the delay, at most one step of quantisation more
        assert delay_ms <= r["link.radio.latency_p50_ms"] <= delay_ms + 100.0 + 1e-6
        assert r["same_turn"] in (True, False) and r["colav_turns"].startswith("{")
    assert (out / "study.png").stat().st_size > 10_000 and (out / "report.html").exists()
