"""The formation body (algorithms.formation_body): both hulls and the sweep towed between them, and the
clearance of an obstacle to it - pointwise, and over a step with both moving - against hand-computed
values and brute-force sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from usvcosim.services.algorithms.formation_body import FormationBody, clearance_series, point_segment_distance


def test_a_target_between_the_hulls_touches_the_sweep():
    b = FormationBody.of([(0.0, -20.0), (0.0, 20.0)], 5.0)
    assert b.clearance((0.0, 0.0), 5.0) == (-5.0, "sweep:0")  # centred on the sweep: overlaps by its radius
    assert b.clearance((10.0, 0.0), 5.0) == (5.0, "sweep:0")
    assert b.clearance((0.0, 40.0), 5.0) == (10.0, "hull:1")
    assert FormationBody.of([(0.0, -20.0), (0.0, 20.0)], 5.0, sweep="none").clearance((0.0, 0.0), 5.0) == (
        10.0, "hull:0")
    assert b.bounding_radius() == 25.0


def test_point_segment_distance_against_hand_computed_values():
    assert point_segment_distance((3.0, 4.0), (0.0, 0.0), (0.0, 10.0)) == 3.0
    assert point_segment_distance((-3.0, -4.0), (0.0, 0.0), (0.0, 10.0)) == 5.0  # beyond the end: to the end
    assert point_segment_distance((1.0, 1.0), (1.0, 1.0), (1.0, 1.0)) == 0.0  # a degenerate segment


@given(st.floats(-200, 200), st.floats(-200, 200), st.floats(-30, 30), st.floats(-30, 30))
def test_clearance_over_a_run_equals_the_pointwise_clearance(on, oe, dn, de):
    hulls = [(10.0 + dn, -20.0 + de), (-5.0, 20.0)]
    b = FormationBody.of(hulls, 5.0)
    series, part = clearance_series(np.array([[hulls[0][0]], [hulls[1][0]]]), np.array([[hulls[0][1]], [hulls[1][1]]]),
                                    5.0, True, np.array([on]), np.array([oe]), 5.0)
    value, name = b.clearance((on, oe), 5.0)
    assert series[0] == pytest.approx(value, abs=1e-9)
    assert {0: "hull:0", 1: "hull:1", 2: "sweep:0"}[int(part[0])] == name or abs(series[0] - value) < 1e-9


@given(st.lists(st.floats(-60.0, 60.0), min_size=6, max_size=6), st.lists(st.floats(-10.0, 10.0), min_size=6,
       max_size=6), st.floats(0.5, 8.0), st.booleans())
def test_clearance_over_a_step_is_the_least_of_the_motion_in_between(start, step, radius, sweep):
    """Row 1 is the least clearance over the step from row 0 to row 1, every position moving linearly in
    between (up to 10 m a coordinate). Oracle: FormationBody.clearance at 4,001 points of that motion.
    Never below the truth (beyond the oracle's spacing), never above the rows' own clearance, a contact
    never missed, and otherwise within what the bodies move in a sixteenth of a step (the sweep is looked
    at every eighth of it; a hull's distance is exact)."""
    a0n, a0e, b0n, b0e, o0n, o0e = start
    b0n += 40.0  # hulls apart
    da_n, da_e, db_n, db_e, do_n, do_e = step
    kind = "segment" if sweep else "none"

    def body(t: float) -> FormationBody:
        return FormationBody.of([(a0n + t * da_n, a0e + t * da_e), (b0n + t * db_n, b0e + t * db_e)], 5.0, kind)

    def clearance(t: float) -> float:
        return body(t).clearance((o0n + t * do_n, o0e + t * do_e), radius)[0]

    series, _ = clearance_series(np.array([[a0n, a0n + da_n], [b0n, b0n + db_n]]),
                                 np.array([[a0e, a0e + da_e], [b0e, b0e + db_e]]), 5.0, sweep,
                                 np.array([o0n, o0n + do_n]), np.array([o0e, o0e + do_e]), radius)
    moved = math.hypot(do_n, do_e) + max(math.hypot(da_n, da_e), math.hypot(db_n, db_e))  # per step, at most
    spacing = moved / 4000
    dense = min(clearance(t) for t in np.linspace(0.0, 1.0, 4001))
    assert series[0] == pytest.approx(clearance(0.0), abs=1e-9)
    assert dense - spacing - 1e-9 <= series[1] <= min(clearance(0.0), clearance(1.0)) + 1e-9
    assert series[1] <= dense + moved / 16 + 1e-9
    assert dense > -spacing or series[1] <= 0.0  # a contact in between is a contact


def test_an_obstacle_through_the_sweep_between_two_rows_is_a_contact():
    """A 0.5 m target crosses the sweep's middle between two rows 0.5 s apart (17 m/s closing): at both
    rows it is 4 m clear of the line, in between its centre is on it."""
    hulls_n, hulls_e = np.array([[0.0, 2.5], [0.0, 2.5]]), np.array([[-20.0, -20.0], [20.0, 20.0]])
    series, part = clearance_series(hulls_n, hulls_e, 5.0, True, np.array([4.0, -4.0 + 2.5]), np.array([0.0, 0.0]),
                                    0.5)
    assert series[0] == pytest.approx(3.5) and series[1] == pytest.approx(-0.5) and int(part[1]) == 2


# --- the collision-course test ---------------------------------------------------------------------

