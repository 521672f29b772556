"""No number changes unnoticed: every shipped scenario, run in-process in lockstep (as `usvcosim run
--in-process` runs it; the thesis suite's checks read the same runs), gives the
timeseries.csv whose sha256 is recorded in tests/golden_timeseries.json (distributed == in-process
is proven by the runtime tests). A hash changes only with a fix that changes what is computed, and
the commit that changes it says why."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = json.loads((ROOT / "tests" / "golden_timeseries.json").read_text())


def test_every_shipped_scenario_has_a_golden_hash():
    shipped = {str(p.relative_to(ROOT / "scenarios")) for p in (ROOT / "scenarios").rglob("*.toml")
               if "campaigns" not in p.relative_to(ROOT / "scenarios").parts}
    assert shipped == set(GOLDEN)


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_timeseries_is_unchanged(name, in_process_run):
    out = in_process_run(name)
    assert json.loads((out / "summary.json").read_text())["completed"]
    assert hashlib.sha256((out / "timeseries.csv").read_bytes()).hexdigest() == GOLDEN[name]
