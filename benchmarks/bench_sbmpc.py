"""Cost of one SB-MPC decision (algorithms/sbmpc.py: every behaviour simulated over the horizon against
every obstacle within d_init) with 1, 5 and 20 targets, beside the thesis's method (caa) stepped on the
same traffic, with the 1-target SB-MPC decision as the baseline in the same process.

    python benchmarks/bench_sbmpc.py [--decisions 300]

A decision is taken every `period_s` (5 s, 50 steps of 0.1 s) and held between; the caa figure is a step's.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from usvcosim.contracts.scenario import Scenario
from usvcosim.services.algorithms.caa import Body
from usvcosim.services.algorithms.caa_method import ConstantAvoidanceAngle
from usvcosim.services.algorithms.colav_method import ColavInput, Route
from usvcosim.services.algorithms.sbmpc import Sbmpc, SbmpcParameters

SCENARIO = Scenario.model_validate({"vessels": [{"name": "a", "east_m": -20.0}, {"name": "b", "east_m": 20.0}],
                                    "mission": {"waypoints": [[0.0, 0.0], [5000.0, 0.0]]}})


def traffic(n: int, rng: np.random.Generator) -> dict[str, Body]:
    out = {}
    for i in range(n):
        r, b = rng.uniform(200.0, 900.0), rng.uniform(-math.pi, math.pi)  # all within d_init
        c, u = rng.uniform(-math.pi, math.pi), rng.uniform(0.0, 6.0)
        out[f"o{i}"] = Body(r * math.cos(b), r * math.sin(b), u * math.cos(c), u * math.sin(c), 5.0)
    return out


def view(k: int, tracks: dict[str, Body]) -> ColavInput:
    route = Route(((0.0, 0.0), (5000.0, 0.0)), 1, 0.0, 0.0)
    return ColavInput(k, k * 0.1, Body(0.0, 0.0, 5.0, 0.0, 25.0), (), tracks, route, 5.0)


def per_decision_us(n: int, decisions: int) -> tuple[float, float]:
    """(SB-MPC µs a decision, caa µs a step) for n targets."""
    tracks = traffic(n, np.random.default_rng(n))
    sbmpc = Sbmpc(SbmpcParameters(), SCENARIO)
    t0 = time.perf_counter()
    for i in range(decisions):
        sbmpc.decide(view(50 * i, tracks))  # one decision each period (5 s)
    sb = (time.perf_counter() - t0) / decisions * 1e6
    caa = ConstantAvoidanceAngle(SCENARIO.colav, SCENARIO)
    steps = max(50, decisions)
    t0 = time.perf_counter()
    for k in range(steps):
        caa.decide(view(k, tracks))
    return sb, (time.perf_counter() - t0) / steps * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--decisions", type=int, default=300)
    args = parser.parse_args()
    base, _ = per_decision_us(1, args.decisions)
    print("µs per SB-MPC decision (ratio to 1 target; caa: µs per step on the same traffic)")
    for n in (1, 5, 20):
        sb, caa = per_decision_us(n, args.decisions)
        print(f"  {n:3d} targets  SB-MPC {sb:9.1f}  {sb / base:6.2f}   caa {caa:9.1f}   "
              f"SB-MPC per step at a 5 s period {sb / 50:7.1f}")


if __name__ == "__main__":
    main()
