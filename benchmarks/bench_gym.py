"""The Gymnasium environment (usvcosim.gym) with the thesis's method as its policy against the same scenario run
plainly in-process (`run_scenario(..., in_process=True)`, the recorder inline, no MCAP), interleaved: the
environment's steps per second and its overhead as the ratio of simulated steps per second.

    python benchmarks/bench_gym.py [--scenario scenarios/thesis/give-way.toml] [--repeat 3]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from statistics import median

import gymnasium
import numpy as np

import usvcosim.gym  # noqa: F401  (registers the environment)
from usvcosim.contracts.scenario_file import load_scenario
from usvcosim.gym import ENV_ID, thesis_policy
from usvcosim.services.runtime.runner import run_scenario

ROOT = Path(__file__).resolve().parents[1]


def episode(scenario: str, seed: int) -> tuple[float, int, int]:
    """(wall s, env steps, sim steps) of one episode with the thesis policy."""
    env = gymnasium.make(ENV_ID, scenario=scenario)
    inner = env.unwrapped
    obs, _ = env.reset(seed=seed)
    policy = thesis_policy(inner)  # type: ignore[arg-type]
    t0, n = time.perf_counter(), 0
    while True:
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        n += 1
        if terminated or truncated:
            break
    wall = time.perf_counter() - t0
    sim = inner.k  # type: ignore[attr-defined]
    env.close()
    return wall, n, sim


def plain(scenario: str) -> tuple[float, int]:
    """(wall s of the stepping, steps) of the scenario run in-process, as a campaign runs it."""
    sc = load_scenario(scenario, ["output.mcap=false", "output.plots=false"])
    with tempfile.TemporaryDirectory() as tmp:
        s = run_scenario(sc, Path(tmp) / "run", in_process=True, plots=False, observer_processes=False).summary
    return s.wall_time_s, s.steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=str(ROOT / "scenarios" / "thesis" / "give-way.toml"))
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    env_rates, sim_rates, plain_rates = [], [], []
    for i in range(args.repeat):
        wall, n, sim = episode(args.scenario, i)
        env_rates.append(n / wall)
        sim_rates.append(sim / wall)
        pw, ps = plain(args.scenario)
        plain_rates.append(ps / pw)
    env_r, sim_r, plain_r = median(env_rates), median(sim_rates), median(plain_rates)
    print(f"{args.scenario}, median of {args.repeat} interleaved")
    print(f"  gym, thesis policy      {env_r:8.1f} env steps/s   {sim_r:8.0f} sim steps/s")
    print(f"  plain in-process        {'':8s}                {plain_r:8.0f} sim steps/s")
    ratios = np.round(np.array(plain_rates) / np.array(sim_rates), 2)
    print(f"  overhead (plain / gym)  {plain_r / sim_r:8.2f}x   per-run ratios {ratios}")


if __name__ == "__main__":
    main()
