"""Angles: the one wrapping function (5.15, 5.17)."""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi


def wrap_pi(a: float) -> float:
    """Angle to (-pi, pi]."""
    w = math.fmod(a + math.pi, TWO_PI)
    if w <= 0.0:
        w += TWO_PI
    return w - math.pi
