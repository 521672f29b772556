"""Angles: the one wrapping function (5.15, 5.17)."""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi


def wrap_pi(a: float) -> float:
    """Angle to (-pi, pi]."""
    w = math.fmod(a + math.pi, TWO_PI)
    if w <= 0.0:
        w += TWO_PI
    return w - math.pi


def wrap_pi_array(a: np.ndarray) -> np.ndarray:
    """wrap_pi element-wise, to the same bits (the same C fmod, the same branch)."""
    w = np.fmod(a + math.pi, TWO_PI)
    return np.where(w <= 0.0, w + TWO_PI, w) - math.pi
