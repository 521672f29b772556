"""Realtime middleware figures: the latency a message sees (transport: publish to receive; emulated
link: publish to release), what the link emulation adds on top, and the realtime tick jitter at
20 Hz and 50 Hz, in one process run by run (the 20 Hz run is the baseline of the ratios).

    python benchmarks/bench_links.py [--duration 10]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from usvcosim.contracts.scenario import load_scenario
from usvcosim.services.runtime.runner import run_scenario

ROOT = Path(__file__).resolve().parents[1]


def measure(rate_hz: float, duration: float, tmp: Path) -> dict:
    sc = load_scenario(ROOT / "scenarios" / "thesis" / "give-way.toml", [
        'simulation.mode="realtime"', f"simulation.step_s={1.0 / rate_hz}", f"simulation.duration_s={duration}",
        "simulation.real_time_factor=1.0", 'formation.placement="per-vessel"', 'colav.placement="per-vessel"',
        "links.radio.delay_s=0.0"])
    s = run_scenario(sc, tmp / f"rt{rate_hz:g}", plots=False).summary
    radio = s["links"]["radio"]
    return {"jitter_p50": s["timing"]["tick_jitter_p50_ms"], "jitter_p99": s["timing"]["tick_jitter_p99_ms"],
            "misses": s["timing"]["deadline_misses"], "transport_p50": radio["transport_p50_ms"],
            "transport_p99": radio["transport_p99_ms"], "link_p50": radio["latency_p50_ms"],
            "link_p99": radio["latency_p99_ms"], "steps": s["steps"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        results = {hz: measure(hz, args.duration, Path(tmp)) for hz in (20.0, 50.0)}
    base = results[20.0]
    print("realtime, give-way scenario, 8 processes (runner, 2 plants, traffic, 2 COLAV, 2 controllers, recorder)")
    print(f"{'':28s}{'20 Hz':>10s}{'50 Hz':>10s}{'ratio':>8s}")
    rows = [("tick jitter p50 [ms]", "jitter_p50"), ("tick jitter p99 [ms]", "jitter_p99"),
            ("deadline misses", "misses"), ("transport p50 [ms]", "transport_p50"),
            ("transport p99 [ms]", "transport_p99"), ("radio link p50 [ms]", "link_p50"),
            ("radio link p99 [ms]", "link_p99")]
    for label, key in rows:
        a, b = base[key], results[50.0][key]
        ratio = f"{b / a:8.2f}" if a else f"{'-':>8s}"
        print(f"  {label:26s}{a:10.3f}{b:10.3f}{ratio}")
    for hz, r in results.items():
        print(f"  emulation adds (link - transport, p50) at {hz:g} Hz: {r['link_p50'] - r['transport_p50']:.3f} ms")


if __name__ == "__main__":
    main()
