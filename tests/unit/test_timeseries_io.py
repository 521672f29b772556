"""timeseries.csv read back: Arrow's parser gives exactly float()'s bits for every text repr() writes
(an independent oracle: Python's own parser), NaN where a field is empty, and the rule for whole rows
(contracts.timeseries.whole_rows) is the same for the reader and for the recorder's row count."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from usvcosim.contracts.timeseries import whole_rows
from usvcosim.services.recorder.writer import count_rows
from usvcosim.services.results.timeseries import read_timeseries

FIELD = st.one_of(st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True).map(repr), st.just(""))


def oracle(text: str) -> float:
    return math.nan if text == "" else float(text)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.lists(FIELD, min_size=3, max_size=3), min_size=1, max_size=40))
def test_every_field_reads_back_as_float_parses_it(tmp_path_factory, rows):
    path = tmp_path_factory.mktemp("ts") / "timeseries.csv"
    path.write_text("t_s,a,b\n" + "".join(",".join(r) + "\n" for r in rows))
    d = read_timeseries(path)
    for i, name in enumerate(("t_s", "a", "b")):
        want = np.array([oracle(r[i]) for r in rows])
        got = d[name]
        assert got.dtype == np.float64 and len(got) == len(rows)
        nan = np.isnan(want)
        assert (np.isnan(got) == nan).all()
        assert (got[~nan].view(np.int64) == want[~nan].view(np.int64)).all()  # the same bits: -0.0 too


def test_a_row_cut_short_is_left_out_wherever_the_cut_fell(tmp_path):
    whole = "t_s,a,b\n0.0,1.5,\n0.1,2.25,3e-05\n"
    last = "0.2,4.5,1e-05"
    for cut in range(len(last)):  # every prefix of the last row: never half a number read as a number
        path = tmp_path / f"cut{cut}.csv"
        path.write_text(whole + last[:cut])
        d = read_timeseries(path)
        assert list(d["t_s"]) == [0.0, 0.1] and d["b"][1] == 3e-05 and math.isnan(d["b"][0])
        assert count_rows(path) == 2
    path = tmp_path / "full.csv"
    path.write_text(whole + last + "\n")
    assert list(read_timeseries(path)["b"][1:]) == [3e-05, 1e-05] and count_rows(path) == 3


def test_a_file_with_only_its_header_has_empty_columns_and_an_empty_file_has_none(tmp_path):
    path = tmp_path / "header.csv"
    path.write_text("t_s,a\n")
    d = read_timeseries(path)
    assert list(d) == ["t_s", "a"] and all(len(v) == 0 and v.dtype == np.float64 for v in d.values())
    assert count_rows(path) == 0
    assert whole_rows(b"") == ([], []) and whole_rows(b"t_s,a") == ([], [])  # no newline: no header yet
