"""The formation body: what an obstacle must not touch. Odin and Frigg tow a mine sweep between them,
so the body is the hulls (discs of the hull radius around each vessel's centre) plus the sweep: by
default the straight segment between neighbouring vessels (scenario order, port to starboard), or
nothing (`formation.sweep = "none"`).

Used by COLAV, for the radius of the formation as one system (6.2.3.3: the circle around the
barycenter that holds the whole body), and by the metrics, for the clearance of every obstacle
(obstacle circle to the nearest point of the body, negative where they overlap).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from usvcosim.services.algorithms.caa import Body

Point = tuple[float, float]


@dataclass(frozen=True)
class FormationBody:
    """Hull centres (north, east) in scenario order, the hull radius, and whether the sweep links them."""

    hulls: tuple[Point, ...]
    hull_radius_m: float
    sweep: bool = True

    @classmethod
    def of(cls, positions: Sequence[Point], hull_radius_m: float, sweep: str = "segment") -> FormationBody:
        return cls(tuple((float(n), float(e)) for n, e in positions), hull_radius_m, sweep == "segment")

    def segments(self) -> list[tuple[Point, Point]]:
        return list(zip(self.hulls, self.hulls[1:], strict=False)) if self.sweep else []

    def barycenter(self) -> Point:
        n = len(self.hulls)
        return sum(p[0] for p in self.hulls) / n, sum(p[1] for p in self.hulls) / n

    def bounding_radius(self, centre: Point | None = None) -> float:
        """The radius about `centre` (default the barycenter) of the circle that holds the whole body:
        the farthest hull centre plus the hull radius (a sweep segment between two hull centres lies
        within that circle already)."""
        return bounding_radius(self.hulls, self.hull_radius_m, centre if centre is not None else self.barycenter())

    def clearance(self, point: Point, radius_m: float) -> tuple[float, str]:
        """(clearance, part): distance from the circle (point, radius) to the nearest part of the body,
        negative where they overlap; part is `hull:<index>` or `sweep:<index>`."""
        best, part = math.inf, ""
        for i, (n, e) in enumerate(self.hulls):
            c = math.hypot(point[0] - n, point[1] - e) - self.hull_radius_m - radius_m
            if c < best:
                best, part = c, f"hull:{i}"
        for i, (a, b) in enumerate(self.segments()):
            c = point_segment_distance(point, a, b) - radius_m
            if c < best:
                best, part = c, f"sweep:{i}"
        return best, part


def point_segment_distance(p: Point, a: Point, b: Point) -> float:
    """Euclidean distance from p to the segment ab."""
    dn, de = b[0] - a[0], b[1] - a[1]
    length2 = dn * dn + de * de
    t = 0.0 if length2 == 0.0 else max(0.0, min(1.0, ((p[0] - a[0]) * dn + (p[1] - a[1]) * de) / length2))
    return math.hypot(p[0] - (a[0] + t * dn), p[1] - (a[1] + t * de))


def _segment_distance(on: np.ndarray, oe: np.ndarray, an: np.ndarray, ae: np.ndarray, bn: np.ndarray,
                      be: np.ndarray) -> np.ndarray:
    """point_segment_distance, element-wise."""
    dn, de = bn - an, be - ae
    length2 = dn * dn + de * de
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(length2 > 0.0, ((on - an) * dn + (oe - ae) * de) / length2, 0.0)
    t = np.clip(np.nan_to_num(t), 0.0, 1.0)
    return np.hypot(on - (an + t * dn), oe - (ae + t * de))


def _hull_between(rn: np.ndarray, re: np.ndarray) -> np.ndarray:
    """Least |r| over each step, r (obstacle minus hull centre, rows,) moving linearly from row k-1 to k."""
    n0, e0, dn, de = rn[:-1], re[:-1], np.diff(rn), np.diff(re)
    d2 = dn * dn + de * de
    with np.errstate(invalid="ignore", divide="ignore"):
        tau = np.where(d2 > 0.0, -(n0 * dn + e0 * de) / d2, 0.0)
    tau = np.clip(np.nan_to_num(tau), 0.0, 1.0)
    return np.hypot(n0 + tau * dn, e0 + tau * de)


def _sweep_between(on: np.ndarray, oe: np.ndarray, an: np.ndarray, ae: np.ndarray, bn: np.ndarray,
                   be: np.ndarray) -> np.ndarray:
    """Least distance from the obstacle's centre to the segment ab over each step, everything moving
    linearly from row k-1 to k, looked at where the centre crosses the segment's line (the cross product
    (b - a) x (o - a), quadratic in the step's fraction tau, changes sign), at that quadratic's vertex
    and at tau = 0, 1/8, ..., 1: exact where the centre crosses the segment (distance 0: a contact is
    never missed), never above what the rows alone give, and otherwise within what the bodies move in
    a sixteenth of a step (a hull's own distance, which is exact, covers the segment's ends)."""
    def at(x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return x[:-1] + tau * np.diff(x)

    sn0, se0, dsn, dse = (bn - an)[:-1], (be - ae)[:-1], np.diff(bn - an), np.diff(be - ae)
    qn0, qe0, dqn, dqe = (on - an)[:-1], (oe - ae)[:-1], np.diff(on - an), np.diff(oe - ae)
    a2 = dsn * dqe - dse * dqn  # f(tau) = a2 tau^2 + a1 tau + a0
    a1 = sn0 * dqe - se0 * dqn + dsn * qe0 - dse * qn0
    a0 = sn0 * qe0 - se0 * qn0
    with np.errstate(invalid="ignore", divide="ignore"):
        root = np.sqrt(a1 * a1 - 4.0 * a2 * a0)
        quadratic = np.abs(a2) > 1e-12 * (np.abs(a1) + np.abs(a0) + 1e-300)
        candidates = [np.where(quadratic, (-a1 + root) / (2.0 * a2), -a0 / a1),
                      np.where(quadratic, (-a1 - root) / (2.0 * a2), np.nan),
                      np.where(quadratic, -a1 / (2.0 * a2), np.nan),
                      *(np.full_like(a0, k / 8.0) for k in range(9))]
    best = np.full(a0.shape, np.inf)
    for tau in candidates:
        valid = np.isfinite(tau) & (tau >= 0.0) & (tau <= 1.0)
        tau = np.where(valid, tau, 0.0)
        d = _segment_distance(at(on, tau), at(oe, tau), at(an, tau), at(ae, tau), at(bn, tau), at(be, tau))
        best = np.where(valid, np.minimum(best, d), best)
    return best


def clearance_series(hulls_n: np.ndarray, hulls_e: np.ndarray, hull_radius_m: float, sweep: bool,
                     obstacle_n: np.ndarray, obstacle_e: np.ndarray, obstacle_radius_m: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    """`FormationBody.clearance` over a whole run at once: hulls_n / hulls_e are (vessels, rows), the
    obstacle (rows,). Returns (clearance per row, index of the nearest part per row: vessel index for
    a hull, vessels + segment index for the sweep).

    Row k is the least clearance over the step that ends there (row 0: at t_0), the positions moving
    linearly between rows: an obstacle small or fast enough to pass through the sweep or a hull between
    two rows (a 1 m target meeting the formation at 17 m/s with step_s = 0.5) is still a contact; only
    the rows were looked at before, and it passed through unreported."""
    def with_steps(at_rows: np.ndarray, over_steps: np.ndarray) -> np.ndarray:
        return np.minimum(at_rows, np.concatenate([at_rows[:1], over_steps])) if len(at_rows) > 1 else at_rows

    radii = hull_radius_m + obstacle_radius_m
    parts = [with_steps(np.hypot(obstacle_n - hulls_n[i], obstacle_e - hulls_e[i]) - radii,
                        _hull_between(obstacle_n - hulls_n[i], obstacle_e - hulls_e[i]) - radii)
             for i in range(len(hulls_n))]
    if sweep:
        for i in range(len(hulls_n) - 1):
            ends = (hulls_n[i], hulls_e[i], hulls_n[i + 1], hulls_e[i + 1])
            parts.append(with_steps(_segment_distance(obstacle_n, obstacle_e, *ends) - obstacle_radius_m,
                                    _sweep_between(obstacle_n, obstacle_e, *ends) - obstacle_radius_m))
    stacked = np.vstack(parts)
    safe = np.where(np.isnan(stacked), np.inf, stacked)
    return safe.min(axis=0), safe.argmin(axis=0)


def kinematics(s: Any) -> tuple[float, float, float, float]:
    """(north, east, velocity north, velocity east) of anything with north_m, east_m, heading_rad,
    surge_mps, sway_mps (a VesselState): body velocities rotated to NED (3.8)."""
    c, sn = math.cos(s.heading_rad), math.sin(s.heading_rad)
    return s.north_m, s.east_m, s.surge_mps * c - s.sway_mps * sn, s.surge_mps * sn + s.sway_mps * c


def bounding_radius(hulls: Sequence[Point], hull_radius_m: float, centre: Point) -> float:
    """FormationBody.bounding_radius of hull centres `hulls` about `centre`."""
    cn, ce = centre
    return max(math.hypot(n - cn, e - ce) for n, e in hulls) + hull_radius_m


def system_of(vessels: Sequence[tuple[float, float, float, float]], hull_radius_m: float) -> Body:
    """The formation as one system (6.2.3.3) from (north, east, velocity north, velocity east) per vessel:
    centre = barycenter, velocity = mean velocity, radius = the circle about the barycenter that holds
    the formation body (hulls and sweep)."""
    n = len(vessels)
    bn = sum(v[0] for v in vessels) / n
    be = sum(v[1] for v in vessels) / n
    vn = sum(v[2] for v in vessels) / n
    ve = sum(v[3] for v in vessels) / n
    return Body(bn, be, vn, ve, bounding_radius([(v[0], v[1]) for v in vessels], hull_radius_m, (bn, be)))
