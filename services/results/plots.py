"""Plots of a run from its timeseries.csv: trajectories with the hulls drawn at intervals, and the
autopilot tracking plots of thesis figs. 8.2-8.4 (surge, yaw rate and heading vs their references,
throttle and nozzle demands)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from usvcosim.contracts.scenario import Scenario
from usvcosim.contracts.vessel import ODIN_FRIGG
from usvcosim.services.results.recording import TimingRecord, read_timing
from usvcosim.services.results.timeseries import barycenter, read_timeseries


def _hull_outline(north: float, east: float, heading: float, scale: float) -> np.ndarray:
    """Pentagon hull in (east, north) plot coordinates."""
    L, B = ODIN_FRIGG.length_m * scale, ODIN_FRIGG.beam_m * scale
    body = np.array([[0.5 * L, 0.0], [0.2 * L, 0.5 * B], [-0.5 * L, 0.5 * B], [-0.5 * L, -0.5 * B],
                     [0.2 * L, -0.5 * B], [0.5 * L, 0.0]])
    c, s = math.cos(heading), math.sin(heading)
    n = north + c * body[:, 0] - s * body[:, 1]
    e = east + s * body[:, 0] + c * body[:, 1]
    return np.c_[e, n]


def make_plots(out_dir: str | Path, scenario: Scenario,
               ca_intervals: Mapping[str, Sequence[tuple[float, float]]] | None = None) -> list[Path]:
    """The run's figures into `plots/`. `ca_intervals`: each obstacle's CA-mode intervals (the summary's
    `obstacles.NAME.ca_intervals_s`), shaded on its distance plot; without them the `ca_mode` column,
    which is CA mode for any obstacle."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    d = read_timeseries(out / "timeseries.csv")
    plots = out / "plots"
    plots.mkdir(exist_ok=True)
    t = d["t_s"]
    vessels = [v.name for v in scenario.vessels]
    written: list[Path] = []
    if len(t) == 0:
        return written

    # trajectories, hulls every ~10 % of the run (enlarged so they are visible at route scale)
    fig, ax = plt.subplots(figsize=(7, 7))
    span = max(np.nanmax(np.abs(np.r_[[d[f"{v}_north_m"] for v in vessels]])),
               np.nanmax(np.abs(np.r_[[d[f"{v}_east_m"] for v in vessels]])), 50.0)
    scale = max(1.0, span / 400.0)
    for i, v in enumerate(vessels):
        color = f"C{i}"
        n, e, psi = d[f"{v}_north_m"], d[f"{v}_east_m"], d[f"{v}_heading_rad"]
        ax.plot(e, n, color=color, label=v)
        for k in np.linspace(0, len(t) - 1, 11).astype(int):
            if np.isfinite(n[k]):
                hull = _hull_outline(n[k], e[k], psi[k], scale)
                ax.fill(hull[:, 0], hull[:, 1], color=color, alpha=0.5)
    if "path_north_m" in d:
        ax.plot(d["path_east_m"], d["path_north_m"], "k--", lw=0.8, label="path (barycenter reference)")
        ax.plot(d["barycenter_east_m"], d["barycenter_north_m"], color="0.4", lw=0.8, label="barycenter")
    if scenario.mission is not None:
        wp = np.array(scenario.mission.waypoints)
        ax.plot(wp[:, 1], wp[:, 0], "kx", ms=8, label="waypoints")
    for j, o in enumerate(scenario.obstacles):
        if f"{o.name}_north_m" in d:
            on, oe = d[f"{o.name}_north_m"], d[f"{o.name}_east_m"]
            ax.plot(oe, on, color=f"C{3 + j}", ls="--", lw=1, label=f"{o.name} ({o.speed_mps:g} m/s)")
            ax.plot(oe[-1], on[-1], "o", color=f"C{3 + j}")
            ax.plot(oe[0], on[0], "s", color=f"C{3 + j}", ms=4)
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{scenario.name}: trajectories (hulls x{scale:.0f} every {t[-1] / 10:.0f} s)")
    written.append(_save(fig, plots / "trajectory.png"))

    panels = [
        ("surge", [("surge_mps", "u"), ("surge_ref_mps", "u_d (filtered)"), ("surge_setpoint_mps", "set-point")],
         "surge [m/s]", ("throttle", "throttle demand")),
        ("yaw_rate", [("yaw_rate_rps", "r"), ("yaw_rate_ref_rps", "r_d")], "yaw rate [rad/s]",
         ("nozzle", "nozzle demand")),
        ("heading", [("heading_rad", "psi"), ("heading_ref_rad", "psi_d (filtered)"),
                     ("heading_setpoint_rad", "set-point")], "heading [deg]", None),
    ]
    for name, series, ylabel, demand in panels:
        rows = 2 if demand else 1
        fig, axes = plt.subplots(rows, len(vessels), figsize=(5 * len(vessels), 3.2 * rows), squeeze=False,
                                 sharex=True)
        for j, v in enumerate(vessels):
            ax = axes[0][j]
            for col, label in series:
                y = d.get(f"{v}_{col}")
                if y is None:
                    continue
                if name == "heading":
                    y = np.degrees(np.unwrap(y) if col == "heading_rad" else y)
                ax.plot(t, y, label=label, linestyle="--" if "set" in label else "-")
            ax.set_title(v)
            ax.set_ylabel(ylabel)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
            if demand:
                col, label = demand
                axes[1][j].plot(t, d[f"{v}_{col}"], color="C3", label=label)
                axes[1][j].set_ylabel(label)
                axes[1][j].set_ylim(-0.05, 1.05)
                axes[1][j].grid(True, alpha=0.3)
            axes[-1][j].set_xlabel("t [s]")
        fig.suptitle(f"{scenario.name}: {name} tracking")
        written.append(_save(fig, plots / f"{name}.png"))
    if "cross_track_error_m" in d:
        written.append(_nsb_plot(t, d, scenario, plots / "nsb.png"))
    for o in scenario.obstacles:
        if f"{o.name}_north_m" in d:
            written.append(_encounter_plot(t, d, scenario, o.name, o.radius_m, plots / f"encounter_{o.name}.png"))
            spans = None if ca_intervals is None else ca_intervals.get(o.name, [])
            written.append(_distance_plot(t, d, scenario, o.name, spans, plots / f"distance_{o.name}.png"))
    if (out / "recording.mcap").exists():
        timing = read_timing(out / "recording.mcap")
        if timing.services:
            written.append(_timing_plot(timing, scenario, plots / "timing.png"))
    return written


#: The least time the timing plot shows (1 µs): its axes are logarithmic, and a step can take "0 ms".
TIMING_FLOOR_MS = 1e-3


def _leading_digit(v: float) -> int:
    return round(v / 10.0 ** math.floor(math.log10(v))) if v > 0 else 0


def _plain_tick(v: float, _pos: int | None = None) -> str:
    return f"{v:g}"


def _timing_plot(timing: TimingRecord, scenario: Scenario, path: Path) -> Path:
    return _save(timing_figure(timing, scenario), path)


def timing_figure(timing: TimingRecord, scenario: Scenario):
    """Per service over the run: the compute time of step() and the wait for its inputs (telemetry,
    services.channels), the deadline misses as vertical lines (realtime). Log axes with plain-number
    ticks (0.01, 0.1, 1, 10 ms): the times span decades (a symlog axis gave two ticks, 0 and 10^0)."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    fig, axes = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    for i, (service, st) in enumerate(timing.services.items()):
        axes[0].plot(st.t_s, np.maximum(st.compute_ms, TIMING_FLOOR_MS), lw=0.8, color=f"C{i % 10}", label=service)
        axes[1].plot(st.t_s, np.maximum(st.wait_ms, TIMING_FLOOR_MS), lw=0.8, color=f"C{i % 10}", label=service)
    for j, (t, late) in enumerate(timing.misses):
        for ax in axes:
            ax.axvline(t, color="red", lw=0.8, alpha=0.6, label="deadline miss" if j == 0 and ax is axes[0] else None)
        if j < 20:  # who was late, for the first misses
            axes[0].annotate(", ".join(late), (t, 1.0), xycoords=("data", "axes fraction"), rotation=90, fontsize=6,
                             color="red", va="top", ha="right")
    axes[0].set_ylabel("step() compute [ms]")
    axes[1].set_ylabel("input wait [ms]")
    axes[1].set_xlabel("t [s] (simulated)")
    for ax in axes:
        ax.set_yscale("log")
        ax.yaxis.set_major_formatter(FuncFormatter(_plain_tick))
        ax.yaxis.set_minor_formatter(FuncFormatter(lambda v, _: _plain_tick(v) if _leading_digit(v) in (2, 5) else ""))
        ax.grid(True, which="major", alpha=0.3)
    axes[0].legend(fontsize=7, ncol=3)
    misses = f", {len(timing.misses)} deadline misses" if timing.misses else ""
    fig.suptitle(f"{scenario.name}: step timing per service ({scenario.simulation.mode}{misses})")
    return fig


def _obstacle_distance(d: dict[str, np.ndarray], scenario: Scenario, name: str) -> np.ndarray:
    bn, be = barycenter(d, [v.name for v in scenario.vessels])
    return np.hypot(bn - d[f"{name}_north_m"], be - d[f"{name}_east_m"])


def _encounter_plot(t, d, scenario: Scenario, name: str, radius: float, path: Path) -> Path:
    """Time-series snapshots like thesis figs. 8.12/8.15/8.17/8.19: before CA mode, after entering it,
    closest to the barycenter, after the encounter."""
    import matplotlib.pyplot as plt

    dist = _obstacle_distance(d, scenario, name)
    ca = d.get("ca_mode", np.zeros_like(t))
    ca = np.nan_to_num(ca)
    entries = np.nonzero(np.diff(ca) > 0)[0]
    k_in = int(entries[0]) + 1 if len(entries) else int(np.nanargmin(dist)) // 2
    k_close = int(np.nanargmin(dist))
    snaps = [("before collision avoidance mode", max(0, k_in - 50)), ("after entering it", min(len(t) - 1, k_in + 150)),
             ("closest to the barycenter", k_close), ("after the encounter", len(t) - 1)]
    fig, axes = plt.subplots(2, 2, figsize=(10, 10))
    vessels = [v.name for v in scenario.vessels]
    for ax, (title, k) in zip(axes.flat, snaps, strict=True):
        for i, v in enumerate(vessels):
            ax.plot(d[f"{v}_east_m"][: k + 1], d[f"{v}_north_m"][: k + 1], color=f"C{i}", lw=1, label=v)
            hull = _hull_outline(d[f"{v}_north_m"][k], d[f"{v}_east_m"][k], d[f"{v}_heading_rad"][k], 3.0)
            ax.fill(hull[:, 0], hull[:, 1], color=f"C{i}")
        on, oe = d[f"{name}_north_m"], d[f"{name}_east_m"]
        ax.plot(oe[: k + 1], on[: k + 1], color="C3", lw=1, ls="--", label=name)
        ax.add_patch(plt.Circle((oe[k], on[k]), max(radius, 5.0), color="C3"))
        ax.add_patch(plt.Circle((oe[k], on[k]), scenario.colav.d_ca_m, color="C3", fill=False, ls=":", lw=0.8))
        if "path_east_m" in d:
            ax.plot(d["path_east_m"][: k + 1], d["path_north_m"][: k + 1], "k:", lw=0.8, label="path")
        ax.set_title(f"t = {t[k]:.0f} s: {title} (d = {dist[k]:.0f} m)", fontsize=9)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("east [m]")
        ax.set_ylabel("north [m]")
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"{scenario.name}: encounter with {name}")
    return _save(fig, path)


def ca_shading(t: np.ndarray, d: dict[str, np.ndarray], name: str, spans: Sequence[tuple[float, float]] | None
               ) -> tuple[np.ndarray, str] | None:
    """Where a distance plot shades CA mode, and its label: the obstacle's own intervals, from the step
    that entered to the one that left (not shaded; an interval open at the end runs to the last row),
    or without them the `ca_mode` column (CA mode for any obstacle); None when there is neither."""
    if spans is not None:
        inside = np.zeros(len(t), dtype=bool)
        last = float(t[-1]) if len(t) else 0.0
        for t_in, t_out in spans:
            inside |= (t >= t_in - 1e-9) & ((t < t_out - 1e-9) | (t_out >= last - 1e-9))
        return inside, f"collision avoidance mode for {name}"
    if "ca_mode" in d:
        return np.nan_to_num(d["ca_mode"]) > 0, "collision avoidance mode (any obstacle)"
    return None


def _distance_plot(t, d, scenario: Scenario, name: str, spans: Sequence[tuple[float, float]] | None,
                   path: Path) -> Path:
    """Distance from the obstacle to the barycenter, its CA mode shaded (figs. 8.14, 8.16, 8.18, 8.20)."""
    import matplotlib.pyplot as plt

    dist = _obstacle_distance(d, scenario, name)
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(t, dist, label=f"barycenter to {name}")
    if (ca := ca_shading(t, d, name, spans)) is not None:
        ax.fill_between(t, 0, dist.max() * 1.05, where=ca[0], color="C1", alpha=0.15, label=ca[1])
    if "critical_mode" in d and np.nansum(d["critical_mode"]) > 0:
        ax.fill_between(t, 0, dist.max() * 1.05, where=np.nan_to_num(d["critical_mode"]) > 0, color="C3",
                        alpha=0.2, label="critical mode (any obstacle)")
    k = int(np.nanargmin(dist))
    ax.annotate(f"min {dist[k]:.1f} m at {t[k]:.0f} s", (t[k], dist[k]), textcoords="offset points", xytext=(10, 10))
    ax.axhline(scenario.colav.d_ca_m, color="k", ls=":", lw=0.8, label="d_ca")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{scenario.name}: distance from {name} to the barycenter")
    return _save(fig, path)


def _nsb_plot(t: np.ndarray, d: dict[str, np.ndarray], scenario: Scenario, path: Path) -> Path:
    """NSB performance like thesis fig. 8.5: path-following errors and formation distances."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    axes[0].plot(t, d["along_track_error_m"], label="along-track error x_pb")
    axes[0].plot(t, d["cross_track_error_m"], label="cross-track error y_pb")
    axes[0].set_ylabel("path error [m]")
    wanted = 2.0 * scenario.formation.cross_track_offset_m
    axes[1].plot(t, d["formation_along_m"], label="along-track separation")
    axes[1].plot(t, d["formation_cross_m"], label="cross-track separation")
    axes[1].axhline(wanted, color="k", ls=":", lw=0.8, label=f"desired {wanted:.0f} m")
    axes[1].axhline(0.0, color="k", ls=":", lw=0.8)
    axes[1].set_ylabel("formation [m]")
    axes[2].plot(t, d["inter_vessel_distance_m"], label="inter-vessel distance")
    axes[2].axhline(scenario.formation.inter_vessel_min_m, color="r", ls="--", lw=0.8, label="d_o")
    axes[2].set_ylabel("distance [m]")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{scenario.name}: NSB performance (thesis fig. 8.5)")
    return _save(fig, path)


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
