"""recording.mcap read back wherever a file was cut (a recorder killed, a full disk): every message of
what was written whole, never an exception. Seen: a cut inside a record's length field raised
struct.error from the mcap reader (the full-disk test, in one full run of the suite)."""

from __future__ import annotations

from pathlib import Path

from usvcosim.contracts.scenario_file import load_scenario
from usvcosim.services.results.recording import read_messages
from usvcosim.services.runtime.runner import run_scenario

ROOT = Path(__file__).resolve().parents[2]


def test_a_recording_cut_anywhere_reads_back_what_was_written_whole(tmp_path):
    sc = load_scenario(ROOT / "scenarios" / "autopilot-step.toml", ["simulation.duration_s=1", "output.plots=false"])
    run_scenario(sc, tmp_path / "run", in_process=True, plots=False)
    data = (tmp_path / "run" / "recording.mcap").read_bytes()
    whole = sum(1 for _ in read_messages(tmp_path / "run" / "recording.mcap"))
    assert whole >= 4 * sc.simulation.steps  # two states and two commands a step at least
    cut_file = tmp_path / "cut.mcap"
    counts = []
    for cut in [*range(64), *range(64, len(data), 5), len(data)]:  # every length field of the header
        cut_file.write_bytes(data[:cut])
        counts.append(sum(1 for _ in read_messages(cut_file)))
    assert counts == sorted(counts), "a longer file never reads back fewer messages"
    assert counts[-1] == whole
