"""Cost of one formation-guidance step for two vessels (thesis ch. 6): the NSB composition alone
(6.9) and the whole guidance step (path sample, LOS, NSB, 6.10-6.11, theta update), against the
ch. 4 autopilot step as the baseline in the same process.

    python benchmarks/bench_nsb.py [--steps 20000]
"""

from __future__ import annotations

import argparse
import math
import time

from usvcosim.contracts.scenario import Autopilot as Gains
from usvcosim.contracts.vessel import ODIN_FRIGG
from usvcosim.services.algorithms.autopilot import Autopilot
from usvcosim.services.algorithms.formation import FormationGuidance, Kinematics, default_offsets


def per_call_us(fn, n: int) -> float:
    t0 = time.perf_counter()
    for i in range(n):
        fn(i)
    return (time.perf_counter() - t0) / n * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    args = parser.parse_args()
    n = args.steps
    g = FormationGuidance([(0.0, 0.0), (1e6, 1e6)], 5.0, default_offsets(2, 20.0), (0.01, 0.1), 20.0, 0.1,
                          10000.0, 1.0, 125.0, 0.01, 0.1)
    d = 20.0 / math.sqrt(2)
    vessels = [Kinematics(d, -d, math.pi / 4, 5.0, 0.0), Kinematics(-d, d, math.pi / 4, 5.0, 0.0)]
    p = [d, -d, -d, d]  # plain floats, as FormationGuidance passes them
    close = [1.0, -1.0, -1.0, 1.0]  # inside d_o: the collision task is active too
    v_b = (3.5, 3.5)
    ap = Autopilot(Gains(), ODIN_FRIGG, 0.1, 5.0, 0.0)
    base = per_call_us(lambda i: ap.step(5.0, 0.3, 0.0, 5.0, 0.0, 0.0), n)
    nsb = per_call_us(lambda i: g.nsb.step(p, math.pi / 4, v_b), n)
    nsb_close = per_call_us(lambda i: g.nsb.step(close, math.pi / 4, v_b), n)
    guidance = per_call_us(lambda i: g.step(i * 0.1, vessels), n)
    print("two vessels, µs per call (ratio to the autopilot step)")
    print(f"  autopilot step (baseline)          {base:8.2f}   1.00")
    print(f"  NSB composition (6.9)              {nsb:8.2f}   {nsb / base:.2f}")
    print(f"  NSB with inter-vessel task active  {nsb_close:8.2f}   {nsb_close / base:.2f}")
    print(f"  full formation guidance step       {guidance:8.2f}   {guidance / base:.2f}")


if __name__ == "__main__":
    main()
