"""The campaign report's figures where nothing could be scored: a short run ends before its target has
passed, so every COLREGs score is missing (the report printed numpy's "Mean of empty slice" warning to
the user's console and the page said "nan")."""

from __future__ import annotations

import warnings

from usvcosim.services.studies.report import role_table, summary_figures


def rows(rule: float | None) -> list[dict]:
    return [{"name": f"r{i}", "completed": True, "o0.name": "target", "o0.role": "give-way", "o0.rule": rule,
             "o0.safety": rule, "o0.rule8": rule, "o0.min_clearance_m": 80.0 + i} for i in range(3)]


def figure(rs: list[dict], name: str):
    return dict((f[0], f[1]) for f in summary_figures(rs, {}))[name]


def test_no_score_gives_an_empty_cell_and_no_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert figure(rows(None), "mean COLREGs score (rule of the role)") == ""
        table = role_table([{"role": "give-way", "rule": None, "safety": None, "rule8": None,
                             "min_clearance_m": 80.0}])
    assert table[0][0] == "give-way" and table[0][1] == 1


def test_scores_are_averaged():
    assert figure(rows(0.5), "mean COLREGs score (rule of the role)") == "0.500"
