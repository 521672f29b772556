"""The timing plot's axes read as numbers: compute and wait times span decades (µs to ms), and its
symlog axes showed two ticks, 0 and 10^0, and the top of the axis as 8.32641x10^-1."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

from usvcosim.contracts.scenario_file import load_scenario
from usvcosim.services.results.plots import timing_figure
from usvcosim.services.results.recording import ServiceTiming, TimingRecord

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "autopilot-step.toml"


def test_timing_axes_are_logarithmic_with_plain_number_labels():
    import matplotlib.pyplot as plt

    t = [0.1 * i for i in range(50)]
    timing = TimingRecord(services={
        "plant@odin": ServiceTiming(t_s=t, compute_ms=[0.0] + [0.04 + 0.01 * i for i in range(49)],
                                    wait_ms=[0.3 + 0.15 * i for i in range(50)])},
        misses=[(2.0, ["plant@odin"])])
    fig = timing_figure(timing, load_scenario(SCENARIO))
    fig.canvas.draw()
    for ax in fig.axes:
        assert ax.get_yscale() == "log"
        lo, hi = ax.get_ylim()
        labels = [(tick.get_loc(), tick.label1.get_text())
                  for tick in ax.yaxis.get_major_ticks() + ax.yaxis.get_minor_ticks()
                  if lo <= tick.get_loc() <= hi and tick.label1.get_text()]
        assert len(labels) >= 3, labels  # enough to read a value off
        for loc, text in labels:
            assert float(text) == loc, (loc, text)  # "0.05", not "5 x 10^-2" or mathtext
    plt.close(fig)
