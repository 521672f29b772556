"""Studies over many runs: parameter sweeps (latency) and campaigns."""
