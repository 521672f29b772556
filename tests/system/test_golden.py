"""No number changes unnoticed: every shipped scenario, run in-process in lockstep, gives the
timeseries.csv whose sha256 is recorded in tests/golden_timeseries.json (distributed == in-process
is proven by the runtime tests). A hash changes only with a fix that changes what is computed, and
the commit that changes it says why."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from usvcosim.contracts.scenario_file import load_scenario
from usvcosim.services.runtime.runner import run_scenario

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = json.loads((ROOT / "tests" / "golden_timeseries.json").read_text())


def test_every_shipped_scenario_has_a_golden_hash():
    shipped = {str(p.relative_to(ROOT / "scenarios")) for p in (ROOT / "scenarios").rglob("*.toml")
               if "campaigns" not in p.relative_to(ROOT / "scenarios").parts}
    assert shipped == set(GOLDEN)


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_timeseries_is_unchanged(name, tmp_path):
    result = run_scenario(load_scenario(ROOT / "scenarios" / name), tmp_path, in_process=True, plots=False)
    assert result.summary.completed
    assert hashlib.sha256((tmp_path / "timeseries.csv").read_bytes()).hexdigest() == GOLDEN[name]
