"""The campaign report: one self-contained report.html (plots embedded as PNG), and the scenario TOML of
every worst and every failed run, so `usvcosim run DIR/worst/NAME.toml` reproduces it exactly.

    usvcosim report DIR      rebuild it from DIR/runs.parquet, DIR/specs.jsonl and DIR/tracks/

The page: the campaign's figures (runs, failures, hits, clearance percentiles, critical mode), the
clearance histogram, clearance over the target's relative bearing and speed with hits and failures
marked, the COLREGs scores by role, the effect of each swept parameter, the worst runs' trajectories
and the table of failed runs.
"""

from __future__ import annotations

import html
import json
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from usvcosim.contracts.campaign import Campaign
from usvcosim.contracts.scenario_file import standalone_document, validate_scenario
from usvcosim.services.studies.compare import by_method, comparison_html, on_the_same_encounters
from usvcosim.services.studies.pages import (
    CSS,
    ROLE_ORDER,
    Row,
    finite_mean,
    html_table,
    num,
    pct,
    png,
    pyplot,
    targets_of,
)
from usvcosim.services.studies.store import read_specs, read_table


def worst_runs(rows: list[Row], n: int) -> list[Row]:
    """The n completed runs with the least clearance (then the lowest score); without obstacles, by the
    lowest score, then the largest formation error."""
    done = [r for r in rows if r.get("completed")]

    def key(r: Row) -> tuple[float, float, float]:
        c = num(r.get("min_clearance_m"))
        s = num(r.get("score_min"))
        f = num(r.get("max_formation_error_m"))
        return (c if not math.isnan(c) else math.inf, s if not math.isnan(s) else math.inf,
                -f if not math.isnan(f) else 0.0)

    return sorted(done, key=key)[:n]


# --- figures ---------------------------------------------------------------------------------------

def fig_clearance_histogram(targets: list[dict[str, Any]], campaign: Campaign) -> str | None:
    c = np.array([num(t.get("min_clearance_m")) for t in targets])
    c = c[np.isfinite(c)]
    if not len(c):
        return None
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.hist(c, bins=min(60, max(10, len(c) // 5)), color="C0", alpha=0.8)
    p = campaign.scores
    for x, label, color in ((0.0, "contact", "C3"), (p.near_miss_range_m, "near miss", "C1"),
                            (p.safe_range_m, "safe range", "C2")):
        ax.axvline(x, color=color, ls="--", lw=1, label=f"{label} ({x:g} m)")
    ax.set_xlabel("least clearance to the formation body (hulls and sweep) [m]")
    ax.set_ylabel("targets")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return png(fig)


def fig_clearance_map(targets: list[dict[str, Any]]) -> str | None:
    pts = [t for t in targets if math.isfinite(num(t.get("relative_bearing_deg")))
           and math.isfinite(num(t.get("speed_mps")))]
    if not pts:
        return None
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.2))
    b = np.array([num(t["relative_bearing_deg"]) for t in pts])
    u = np.array([num(t["speed_mps"]) for t in pts])
    c = np.array([num(t.get("min_clearance_m")) for t in pts])
    sc = ax.scatter(b, u, c=np.clip(c, 0, 200), cmap="viridis", s=18, vmin=0, vmax=200)
    fig.colorbar(sc, ax=ax, label="least clearance [m] (200+ clipped)")
    hit = c <= 0.0
    if hit.any():
        ax.scatter(b[hit], u[hit], marker="x", color="red", s=60, label="hit (clearance <= 0)")
    failed = np.array([not t.get("completed") for t in pts])
    if failed.any():
        ax.scatter(b[failed], u[failed], marker="s", facecolors="none", edgecolors="black", s=60,
                   label="run failed")
    ax.set_xlim(-180, 180)
    ax.set_xticks(range(-180, 181, 45))
    ax.set_xlabel("relative bearing of the target at detection [deg] (+ starboard)")
    ax.set_ylabel("target speed [m/s]")
    if hit.any() or failed.any():
        ax.legend(fontsize=8, loc="upper right")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return png(fig)


def fig_scores_by_role(targets: list[dict[str, Any]]) -> str | None:
    by: dict[str, list[float]] = defaultdict(list)
    for t in targets:
        s = num(t.get("rule"))
        if math.isfinite(s):
            by[str(t.get("role"))].append(s)
    roles = [r for r in ROLE_ORDER if by.get(r)] + sorted(set(by) - set(ROLE_ORDER))
    if not roles:
        return None
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.boxplot([by[r] for r in roles], showmeans=True)
    ax.set_xticks(range(1, len(roles) + 1), [f"{r}\n(n={len(by[r])})" for r in roles])
    ax.set_ylim(-0.05, 1.05)
    ax.set_ylabel("COLREGs score of the role's rule")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return png(fig)


def fig_sweeps(rows: list[Row]) -> str | None:
    params = sorted({k for r in rows for k in r if k.startswith("param.")})
    params = [p for p in params if len({json.dumps(r.get(p)) for r in rows}) > 1]
    metrics = [m for m in ("min_clearance_m", "score_min", "max_formation_error_m", "max_cross_track_error_m")
               if any(math.isfinite(num(r.get(m))) for r in rows)]
    if not params or not metrics:
        return None
    plt = pyplot()
    fig, axes = plt.subplots(len(params), len(metrics), figsize=(3.0 * len(metrics) + 0.5, 2.6 * len(params) + 0.4),
                             squeeze=False)
    failed = [not r.get("completed") for r in rows]
    for i, p in enumerate(params):
        x = [num(r.get(p)) for r in rows]
        for j, m in enumerate(metrics):
            ax = axes[i][j]
            y = [num(r.get(m)) for r in rows]
            ax.plot(x, y, "o", ms=4, alpha=0.7)
            bad = [(a, b) for a, b, f in zip(x, y, failed, strict=True) if f]
            if bad:
                ax.plot(*zip(*bad, strict=True), "s", mfc="none", mec="black", label="failed")
            ax.set_xlabel(p[len("param."):], fontsize=8)
            ax.set_title(m, fontsize=9)
            ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return png(fig)


def fig_track(out: Path, row: Row, vessels: list[str], obstacles: list[str]) -> str | None:
    path = out / "tracks" / f"{row['name']}.npz"
    if not path.exists():
        return None
    tr = np.load(path)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(4.6, 4.2))
    for i, v in enumerate(vessels):
        if f"{v}_east_m" in tr:
            ax.plot(tr[f"{v}_east_m"], tr[f"{v}_north_m"], lw=1, color=f"C{i}", label=v)
    if len(vessels) > 1 and all(f"{v}_east_m" in tr for v in vessels):
        for k in range(0, len(tr["t_s"]), max(1, len(tr["t_s"]) // 12)):  # the sweep, now and then
            ax.plot([tr[f"{v}_east_m"][k] for v in vessels], [tr[f"{v}_north_m"][k] for v in vessels],
                    color="0.5", lw=0.8)
    for j, o in enumerate(obstacles):
        if f"{o}_east_m" in tr:
            ax.plot(tr[f"{o}_east_m"], tr[f"{o}_north_m"], lw=1, ls="--", color=f"C{j + 3}", label=o)
            t_min = num(row.get(f"o{j}.t_min_clearance_s"))
            if math.isfinite(t_min):
                k = int(np.argmin(np.abs(tr["t_s"] - t_min)))
                ax.plot(tr[f"{o}_east_m"][k], tr[f"{o}_north_m"][k], "o", color=f"C{j + 3}")
                for v in vessels:
                    ax.plot(tr[f"{v}_east_m"][k], tr[f"{v}_north_m"][k], ".", color="black")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    c = num(row.get("min_clearance_m"))
    ax.set_title(f"{row['name']}\nleast clearance {c:.1f} m" if math.isfinite(c) else row["name"], fontsize=8)
    ax.legend(fontsize=7)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return png(fig)


# --- the page ----------------------------------------------------------------------------------------

def _fixed(x: float) -> str:
    return f"{x:.3f}" if math.isfinite(x) else ""


def by_run(targets: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per run, whether any of its targets was crossed ahead of / turned to port for (the breach columns)."""
    runs: dict[Any, dict[str, Any]] = {}
    for t in targets:
        r = runs.setdefault(t["run"], {"crossed_ahead": False, "port_turn": False})
        r["crossed_ahead"] |= bool(t.get("crossed_ahead"))
        r["port_turn"] |= bool(t.get("port_turn"))
    return list(runs.values())


def summary_figures(rows: list[Row], meta: dict[str, Any]) -> list[list[Any]]:
    targets = targets_of(rows)
    clear = [num(t.get("min_clearance_m")) for t in targets]
    done = [r for r in rows if r.get("completed")]
    least = [num(r.get("min_clearance_m")) for r in done if r.get("min_clearance_m") is not None]
    last = meta.get("last", {})
    figures: list[list[Any]] = [
        ["runs", len(rows)], ["completed", len(done)], ["failed", len(rows) - len(done)],
        ["timed out", sum(bool(r.get("timed_out")) for r in rows)],
        ["runs with a hit (clearance <= 0)", sum(bool(r.get("collision")) for r in rows)],
        ["targets", len(targets)],
        ["least clearance per target p01 / p05 / median [m]",
         " / ".join(f"{pct(clear, q):.1f}" for q in (1, 5, 50)) if targets else ""],
        ["least clearance per encounter p01 / p05 / median [m]",
         " / ".join(f"{pct(least, q):.1f}" for q in (1, 5, 50)) if least else ""],
        ["runs that crossed ahead of a vessel to give way to", sum(bool(t.get("crossed_ahead")) for t in by_run(
            targets))],
        ["runs that turned to port for a head-on or starboard-crossing vessel",
         sum(bool(t.get("port_turn")) for t in by_run(targets))],
        ["runs that needed critical mode", sum(bool(r.get("critical_mode")) for r in rows)],
        ["mean COLREGs score (rule of the role)",
         _fixed(finite_mean([num(t.get('rule')) for t in targets]))],
        ["wall time of the last session [s]", last.get("wall_s")],
        ["runs per minute", last.get("runs_per_min")], ["Dask workers", last.get("workers")],
        ["scheduler", last.get("scheduler")],
    ]
    return figures


def role_table(targets: list[dict[str, Any]]) -> list[list[Any]]:
    by: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for t in targets:
        by[str(t.get("role"))].append(t)
    out = []
    for role in [r for r in ROLE_ORDER if r in by] + sorted(set(by) - set(ROLE_ORDER)):
        ts = by[role]

        def mean(key: str, ts: list[dict[str, Any]] = ts) -> float:
            return finite_mean([num(t.get(key)) for t in ts])

        agree = [t for t in ts if t.get("colav_role") is not None]
        out.append([role, len(ts), mean("safety"), mean("rule8"), mean("rule"),
                    sum(num(t.get("min_clearance_m")) <= 0 for t in ts),
                    f"{sum(t.get('colav_role') == role for t in agree)}/{len(agree)}" if agree else ""])
    return out


def write_report(out: Path, runs: list[Any] | None = None) -> Path:
    """report.html, worst/NAME.toml and failed/NAME.toml from what DIR holds."""
    import tomli_w

    out = Path(out)
    meta = json.loads((out / "campaign.json").read_text())
    campaign = Campaign.model_validate(meta["campaign"])
    rows = read_table(out)
    specs = {s.name: s for s in (runs if runs is not None else read_specs(out))}
    targets = targets_of(rows)
    worst = worst_runs(rows, campaign.worst)
    failed = [r for r in rows if not r.get("completed")]

    for folder, chosen in (("worst", worst), ("failed", failed)):
        (out / folder).mkdir(exist_ok=True)
        for old in (out / folder).glob("*.toml"):
            old.unlink()
        for r in chosen:
            spec = specs.get(r["name"])
            if spec is not None:
                doc = standalone_document(validate_scenario(spec.document, r["name"], spec.source_dir))
                doc.pop("output", None)  # the defaults: plots and the MCAP recording, for a look at it
                (out / folder / f"{r['name']}.toml").write_text(
                    f"# {campaign.name}: run {r['name']} ({r.get('source')}); reproduce with\n"
                    f"#   usvcosim run {folder}/{r['name']}.toml\n" + tomli_w.dumps(doc))

    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(campaign.name)}</title>"
             f"<style>{CSS}</style></head><body>",
             f"<h1>Campaign {html.escape(campaign.name)}</h1>",
             f"<p>{html.escape(campaign.description)}</p>" if campaign.description else "",
             "<h2>Figures</h2>", html_table(summary_figures(rows, meta), ["", ""])]
    images = [("Least clearance of every target", fig_clearance_histogram(targets, campaign)),
              ("Clearance over relative bearing and target speed", fig_clearance_map(targets)),
              ("COLREGs scores by role (Woerner 2016, 2019; services/algorithms/colregs_scores.py)",
               fig_scores_by_role(targets)),
              ("Swept parameters", fig_sweeps(rows))]
    for title, img in images:
        if img:
            parts += [f"<h2>{html.escape(title)}</h2>", f"<img alt='{html.escape(title)}' src='{img}'>"]
    if targets:
        parts += ["<h2>By role</h2>", "<p>role: the evaluator's, from the geometry at detection; COLAV agrees: "
                  "how often the COLAV under test classified it the same.</p>",
                  html_table(role_table(targets), ["role", "targets", "safety", "rule 8", "rule score", "hits",
                                               "COLAV agrees"])]
    methods = by_method(rows)
    if len(methods) > 1:  # a sweep over colav.method or a method's parameters
        parts += ["<h2>COLAV methods side by side</h2>", *comparison_html(on_the_same_encounters(methods))]
    if worst:
        parts.append(f"<h2>The worst {len(worst)} runs</h2><p>Each one's scenario is in <code>worst/</code>: "
                     "<code>usvcosim run worst/NAME.toml</code> reproduces it.</p>")
        parts.append(html_table([[r["name"], r.get("source"), num(r.get("min_clearance_m")), num(r.get("score_min")),
                              r.get("collision_parts"), r.get("critical_mode")] for r in worst],
                            ["run", "from", "least clearance [m]", "least score", "hit parts", "critical mode"]))
        cells = []
        for r in worst:
            spec = specs.get(r["name"])
            vessels = [v["name"] for v in spec.document.get("vessels", [])] if spec else []
            obstacles = [o["name"] for o in spec.document.get("obstacles", [])] if spec else []
            img = fig_track(out, r, vessels, obstacles)
            if img:
                cells.append(f"<img alt='trajectories of {html.escape(r['name'])}' src='{img}'>")
        parts.append("<div class='grid'>" + "".join(cells) + "</div>")
    parts.append(f"<h2>Failed runs ({len(failed)})</h2>")
    if failed:
        parts.append("<p>Each one's scenario is in <code>failed/</code>.</p>")
        parts.append(html_table([[r["name"], r.get("failed_service"), r.get("failure"), r.get("timed_out"),
                              r.get("steps")] for r in failed],
                            ["run", "failed", "reason", "timed out", "steps done"]))
    else:
        parts.append("<p>none</p>")
    parts.append("</body></html>")
    path = out / "report.html"
    tmp = out / "report.html.part"
    tmp.write_text("\n".join(parts))
    tmp.replace(path)
    return path
