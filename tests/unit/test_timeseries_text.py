"""contracts.timeseries.row_text against its oracle: repr() of every float, the integer's digits,
empty for None, joined by commas (what timeseries.csv has always held)."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from usvcosim.contracts.timeseries import row_text


def by_repr(values: list[float | int | None]) -> str:
    return ",".join("" if v is None else repr(v) for v in values)


# every float there is (subnormals, ±0, NaN, ±inf), and values around the layouts' edges: repr() turns
# to an exponent below 1e-4 and from 1e16, pydantic-core's writer below 1e-5 and from 1e16
EDGES = [1e-4, 9.999999999999999e-05, 1e-5, 1.0000000000000001e-05, 9.99999e-06, 1e16, 9999999999999998.0,
         1e15, 0.0001234, 10.00001, 100.00001, 0.00001, 5e-324, 1.7976931348623157e308, 0.0, -0.0, 0.1]
numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                    st.floats(min_value=-1e-3, max_value=1e-3),
                    st.sampled_from(EDGES + [-x for x in EDGES]),
                    st.integers(min_value=-(10**6), max_value=10**6),
                    st.none())


@given(st.lists(numbers, max_size=60))
def test_row_text_is_repr_of_every_value(values: list[float | int | None]) -> None:
    assert row_text(values) == by_repr(values)


def test_the_layouts_that_differ_are_written_by_repr() -> None:
    values = [2e-05, -7.5e-07, 1e-07, 1e+20, -1.5e+16, math.nan, math.inf, -math.inf, None, 0.00012, 3]
    assert row_text(values) == "2e-05,-7.5e-07,1e-07,1e+20,-1.5e+16,nan,inf,-inf,,0.00012,3"


def test_empty_and_all_missing() -> None:
    assert row_text([]) == ""
    assert row_text([None, None, None]) == ",,"
