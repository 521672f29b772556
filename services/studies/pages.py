"""What the campaign pages share (report.html, compare.html): figures as embedded PNG, tables, numbers that
may be missing, percentiles and means of the finite values, a run's targets, the pages' style."""

from __future__ import annotations

import base64
import html
import io
import math
from typing import Any

import numpy as np

from usvcosim.services.algorithms.stats import percentile

Row = dict[str, Any]


def pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def png(fig: Any) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=96)
    pyplot().close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def num(x: Any) -> float:
    return float(x) if isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) else math.nan


def targets_of(rows: list[Row]) -> list[dict[str, Any]]:
    """One record per (run, obstacle): the o{i}.* columns without their prefix, with the run's name."""
    out = []
    for r in rows:
        i = 0
        while r.get(f"o{i}.name") is not None:
            rec = {k[len(f"o{i}."):]: v for k, v in r.items() if k.startswith(f"o{i}.")}
            rec.update(run=r["name"], completed=r.get("completed"), drawn_role=r.get(f"t{i}.drawn_role"),
                       behaviour=r.get(f"t{i}.behaviour"))
            out.append(rec)
            i += 1
    return out


ROLE_ORDER = ("head-on", "give-way", "stand-on", "overtaking", "overtaken", "static", "none")


def html_table(rows: list[list[Any]], head: list[str]) -> str:
    def cell(x: Any) -> str:
        if isinstance(x, float):
            return f"{x:.4g}" if math.isfinite(x) else ""
        return html.escape("" if x is None else str(x))

    out = ["<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>"]
    out += ["<tr>" + "".join(f"<td>{cell(x)}</td>" for x in r) + "</tr>" for r in rows]
    return "\n".join(out) + "</table>"


def pct(values: list[float], q: float) -> float:
    """stats.percentile of the finite values; NaN (shown as "nan") when there are none."""
    p = percentile([x for x in values if math.isfinite(x)], q)
    return math.nan if p is None else p


def finite_mean(values: list[float]) -> float:
    """The mean of the finite values (NaN when there are none: no numpy warning on the console)."""
    v = [x for x in values if math.isfinite(x)]
    return float(np.mean(v)) if v else math.nan


CSS = """body{font-family:sans-serif;max-width:1100px;margin:1em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0 1.5em}td,th{border:1px solid #ccc;padding:3px 8px;font-size:13px}
th{background:#f3f3f3}img{max-width:100%}.grid{display:flex;flex-wrap:wrap;gap:8px}.grid img{width:340px}
code{background:#f3f3f3;padding:1px 4px}"""
