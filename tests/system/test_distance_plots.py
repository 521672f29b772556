"""Each obstacle's distance plot shades the CA mode that was for that obstacle (the summary's
`ca_intervals_s`, from COLAV's encounter records): it shaded the `ca_mode` column, CA mode for any
obstacle, so the buoy's plot showed the ferry's avoidance as its own."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from usvcosim.contracts.scenario_file import load_scenario
from usvcosim.services.results import plots
from usvcosim.services.results.plots import ca_shading
from usvcosim.services.results.timeseries import read_timeseries
from usvcosim.services.runtime.runner import run_scenario

DEFAULT = Path(__file__).resolve().parents[2] / "scenarios" / "default.toml"


def test_each_distance_plot_shades_its_own_obstacles_ca_mode(tmp_path, monkeypatch):
    seen = {}
    real = plots.make_plots

    def spy(out_dir, scenario, ca_intervals=None):
        seen["spans"] = ca_intervals
        return real(out_dir, scenario, ca_intervals)

    monkeypatch.setattr(plots, "make_plots", spy)
    result = run_scenario(load_scenario(DEFAULT, ["output.mcap=false"]), tmp_path, in_process=True, plots=True)
    s = result.summary
    assert s.completed and s.obstacles is not None and len(s.obstacles) == 2
    assert seen["spans"] == {name: o.ca_intervals_s for name, o in s.obstacles.items()}
    assert {f"plots/distance_{name}.png" for name in s.obstacles} <= set(s.plots)

    d = read_timeseries(tmp_path / "timeseries.csv")
    t, any_ca = d["t_s"], np.nan_to_num(d["ca_mode"]) > 0
    own = {name: ca_shading(t, d, name, o.ca_intervals_s)[0] for name, o in s.obstacles.items()}  # type: ignore[index]
    a, b = own.values()
    assert a.any() and b.any() and not (a & b).any()  # met one after the other: no step shaded on both plots
    assert np.array_equal(a | b, any_ca)  # together the formation's CA mode, step for step
    assert ca_shading(t, d, "buoy", None)[1].endswith("(any obstacle)")  # type: ignore[index]
