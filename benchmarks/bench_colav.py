"""Cost of one COLAV step (thesis ch. 5: cones, merging, COLREGs, mode logic) against 1, 10 and 100
obstacles, with the 1-obstacle step as the baseline in the same process.

    python benchmarks/bench_colav.py [--steps 2000]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from usvcosim.services.algorithms.caa import Body
from usvcosim.services.algorithms.colav import Colav
from usvcosim.services.algorithms.colav_geometry import ColavParameters


def obstacles(n: int, rng: np.random.Generator) -> dict[str, Body]:
    out = {}
    for i in range(n):
        r, b = rng.uniform(200.0, 340.0), rng.uniform(-math.pi, math.pi)  # all inside d_ca: cones computed
        c, u = rng.uniform(-math.pi, math.pi), rng.uniform(0.0, 3.0)
        out[f"o{i}"] = Body(r * math.cos(b), r * math.sin(b), u * math.cos(c), u * math.sin(c), 5.0)
    return out


def per_step_us(n: int, steps: int) -> float:
    rng = np.random.default_rng(n)
    obs = obstacles(n, rng)
    colav = Colav(ColavParameters.defaults())
    system = Body(0.0, 0.0, 3.5, 3.5, 25.0)
    t0 = time.perf_counter()
    for k in range(steps):
        colav.step(k * 0.1, system, math.pi / 4, obs)
    return (time.perf_counter() - t0) / steps * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    args = parser.parse_args()
    base = per_step_us(1, args.steps)
    print("µs per COLAV step (ratio to 1 obstacle)")
    for n in (1, 10, 100):
        us = base if n == 1 else per_step_us(n, max(200, args.steps // n))
        print(f"  {n:4d} obstacles  {us:10.1f}   {us / base:6.2f}")


if __name__ == "__main__":
    main()
