"""COLAV methods side by side on the same encounters: a campaign swept over `colav.method` (or a method's
parameters, `colav.methods.<name>.<key>`) compares its groups in its report.html; two or more campaign
folders compare as wholes (`usvcosim report --compare DIR1 DIR2 [--out compare.html]`).

Only the encounters every group ran are compared (a run's encounter is its source and seed), so a figure
of one group is never over other situations than another's. Per group: hits, the per-encounter least
clearance (what the formation came through: the least over its targets) and the per-target one, each
rule's COLREGS score by the evaluator's role, the time in CA mode, the route deviation and the time lost
against sailing the route at the mission speed.
"""

from __future__ import annotations

import html
import json
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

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
from usvcosim.services.studies.store import read_table

METHOD_KEYS = "param.colav."


def method_label(row: Row) -> str:
    """The COLAV settings a run's group is known by: its method, and the colav.* values swept beside it."""
    keys = sorted(k for k in row if k.startswith(METHOD_KEYS) and k != METHOD_KEYS + "method" and row[k] is not None)
    method = row.get("colav_method") or row.get(METHOD_KEYS + "method") or "caa"
    return ", ".join([str(method), *(f"{k[len(METHOD_KEYS):]}={row[k]}" for k in keys)])


def by_method(rows: list[Row]) -> dict[str, list[Row]]:
    """A campaign's runs grouped by their swept COLAV settings (one group when none is swept)."""
    out: dict[str, list[Row]] = defaultdict(list)
    for r in rows:
        out[method_label(r)].append(r)
    return dict(out)


def encounter(row: Row) -> tuple[str, int]:
    return str(row.get("source")), int(row.get("seed") or 0)


def on_the_same_encounters(groups: dict[str, list[Row]]) -> dict[str, list[Row]]:
    """Each group's runs of the encounters every group ran, in one order."""
    common = set.intersection(*({encounter(r) for r in rows} for rows in groups.values())) if groups else set()
    return {label: sorted((r for r in rows if encounter(r) in common), key=encounter) for label, rows in groups.items()}


def _ca_time(row: Row) -> float:
    i, total = 0, 0.0
    while row.get(f"o{i}.name") is not None:
        total += num(row.get(f"o{i}.ca_time_s")) if math.isfinite(num(row.get(f"o{i}.ca_time_s"))) else 0.0
        i += 1
    return total


def method_table(groups: dict[str, list[Row]]) -> list[list[Any]]:
    out = []
    for label, rows in groups.items():
        done = [r for r in rows if r.get("completed")]
        least = [num(r.get("min_clearance_m")) for r in done]
        per_target = [num(t.get("min_clearance_m")) for t in targets_of(done)]
        out.append([label, len(rows), len(rows) - len(done), sum(bool(r.get("collision")) for r in rows),
                    " / ".join(f"{pct(least, q):.1f}" for q in (1, 5, 50)), pct(per_target, 5),
                    finite_mean([num(t.get("rule")) for t in targets_of(done)]),
                    sum(bool(r.get("rule_breaches")) for r in done),
                    sum(bool(r.get("critical_mode")) for r in done), finite_mean([_ca_time(r) for r in done]),
                    finite_mean([num(r.get("max_cross_track_error_m")) for r in done]),
                    finite_mean([num(r.get("time_lost_s")) for r in done])])
    return out


METHOD_HEAD = ["method", "runs", "failed", "runs with a hit", "least clearance per encounter p01 / p05 / median [m]",
               "per target p05 [m]", "mean rule score", "runs that crossed ahead or turned to port",
               "runs in critical mode", "mean time in CA mode [s]",
               "mean max cross-track error [m]", "mean time lost [s]"]


def role_table(groups: dict[str, list[Row]]) -> list[list[Any]]:
    """Per evaluator's role (the rule it scores: 14 head-on, 15-16 give-way, 17 stand-on, 13 overtaking) and
    method: targets, hits, the median clearance, the rule's mean score, rule 8's."""
    by: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for label, rows in groups.items():
        for t in targets_of([r for r in rows if r.get("completed")]):
            by[(str(t.get("role")), label)].append(t)
    roles = [r for r in ROLE_ORDER if any(k[0] == r for k in by)] + sorted({k[0] for k in by} - set(ROLE_ORDER))
    out = []
    for role in roles:
        for label in groups:
            ts = by.get((role, label), [])
            if ts:
                out.append([role, label, len(ts), sum(num(t.get("min_clearance_m")) <= 0 for t in ts),
                            pct([num(t.get("min_clearance_m")) for t in ts], 50),
                            finite_mean([num(t.get("rule")) for t in ts]),
                            finite_mean([num(t.get("rule8")) for t in ts])])
    return out


ROLE_HEAD = ["role", "method", "targets", "hits", "median clearance [m]", "rule score", "rule 8"]


def fig_clearance_cdf(groups: dict[str, list[Row]]) -> str | None:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.6))
    drawn = False
    for i, (label, rows) in enumerate(groups.items()):
        c = np.sort([x for r in rows if math.isfinite(x := num(r.get("min_clearance_m")))])
        if len(c):
            ax.step(c, np.arange(1, len(c) + 1) / len(c), where="post", color=f"C{i}", label=label)
            drawn = True
    if not drawn:
        plt.close(fig)
        return None
    ax.axvline(0.0, color="C3", ls="--", lw=1, label="contact")
    ax.set_xlabel("least clearance of an encounter (over its targets) [m]")
    ax.set_ylabel("share of encounters")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return png(fig)


def fig_paired(groups: dict[str, list[Row]]) -> str | None:
    """Encounter by encounter, the first two groups' least clearance against each other."""
    labels = list(groups)[:2]
    if len(labels) < 2:
        return None
    a = {encounter(r): num(r.get("min_clearance_m")) for r in groups[labels[0]]}
    b = {encounter(r): num(r.get("min_clearance_m")) for r in groups[labels[1]]}
    pairs = [(a[k], b[k]) for k in a if k in b and math.isfinite(a[k]) and math.isfinite(b[k])]
    if not pairs:
        return None
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(4.6, 4.4))
    x, y = zip(*pairs, strict=True)
    ax.plot(x, y, "o", ms=4, alpha=0.7)
    top = max(max(x), max(y), 1.0)
    ax.plot([min(0.0, *x, *y), top], [min(0.0, *x, *y), top], color="0.5", lw=1)
    ax.set_xlabel(f"{labels[0]}: least clearance [m]", fontsize=8)
    ax.set_ylabel(f"{labels[1]}: least clearance [m]", fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return png(fig)


def comparison_html(groups: dict[str, list[Row]]) -> list[str]:
    """The side-by-side section (tables and figures) of groups already on the same encounters."""
    n = len(next(iter(groups.values()), []))
    parts = [f"<p>{len(groups)} methods on the same {n} encounters.</p>",
             html_table(method_table(groups), METHOD_HEAD),
             "<h3>By role (the evaluator's, at detection)</h3>", html_table(role_table(groups), ROLE_HEAD)]
    for title, img in (("Least clearance of every encounter", fig_clearance_cdf(groups)),
                       ("Encounter by encounter", fig_paired(groups))):
        if img:
            parts += [f"<h3>{html.escape(title)}</h3>", f"<img alt='{html.escape(title)}' src='{img}'>"]
    return parts


def write_comparison(folders: list[Path], path: Path) -> Path:
    """compare.html of two or more campaign folders, each one group (its method group, when it swept one
    COLAV method only; else its campaign name and each group), on the encounters all of them ran."""
    groups: dict[str, list[Row]] = {}
    for folder in folders:
        name = json.loads((folder / "campaign.json").read_text())["campaign"]["name"]
        inner = by_method(read_table(folder))
        for label, rows in inner.items():
            key = label if len(inner) > 1 else f"{name} ({label})"
            if key in groups:
                key = f"{folder}: {key}"
            groups[key] = rows
    same = on_the_same_encounters(groups)
    title = "COLAV methods side by side: " + ", ".join(same)
    page = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{CSS}</style></head><body><h1>{html.escape(title)}</h1>",
            "<p>" + ", ".join(f"<code>{html.escape(str(f))}</code>" for f in folders) + "</p>",
            *comparison_html(same), "</body></html>"]
    tmp = path.with_name(path.name + ".part")
    tmp.write_text("\n".join(page))
    tmp.replace(path)
    return path
