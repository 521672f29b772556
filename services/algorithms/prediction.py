"""The formation's predicted motion for a course change (beyond the thesis; README, "How it decides"):
the barycenter turns from its course onto the new one the short way on the path's circle of radius
R_c (6.58) at the commanded speed U_d, then holds it; the others keep their velocity (3.20). Pure
numerics, numpy over (course, time)."""

from __future__ import annotations

import math

import numpy as np

from usvcosim.services.algorithms.angles import wrap_pi_array
from usvcosim.services.algorithms.caa import Body


def predicted_clearance(system: Body, others: list[Body], courses: list[float], speed_mps: float,
                        turn_radius_m: float, horizon_s: float, step_s: float) -> np.ndarray:
    """Per course, the least predicted clearance (centre distance minus both radii) to any of `others`
    over `horizon_s`, sampled every `step_s`."""
    u, r = speed_mps, turn_radius_m
    t = np.arange(0.0, horizon_s + 1e-9, step_s)[None, :]
    chi0 = system.course
    turn = wrap_pi_array(np.asarray(courses, dtype=float) - chi0)[:, None]
    sign = np.where(turn >= 0.0, 1.0, -1.0)
    t_turn = np.abs(turn) * r / u
    on_arc = t < t_turn
    heading = chi0 + sign * (u / r) * np.minimum(t, t_turn)  # the heading reached so far
    # on the circle: n = n0 + s R (sin h - sin chi0), e = e0 - s R (cos h - cos chi0); then straight
    n_arc = sign * r * (np.sin(heading) - math.sin(chi0))
    e_arc = -sign * r * (np.cos(heading) - math.cos(chi0))
    after = np.maximum(t - t_turn, 0.0)
    north = system.north_m + n_arc + np.where(on_arc, 0.0, u * after * np.cos(heading))
    east = system.east_m + e_arc + np.where(on_arc, 0.0, u * after * np.sin(heading))
    least = np.full(len(courses), np.inf)
    for o in others:
        d = np.hypot(o.north_m + o.velocity_north * t - north, o.east_m + o.velocity_east * t - east)
        least = np.minimum(least, d.min(axis=1) - system.radius_m - o.radius_m)
    return least
