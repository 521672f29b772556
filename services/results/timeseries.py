"""Read timeseries.csv (columns: contracts.timeseries) into one float array per column (NaN where empty)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np


def read_timeseries(path: str | Path) -> dict[str, np.ndarray]:
    """Every whole row (a last row cut short by a crash or a full disk is left out)."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        rows = [r for r in reader if len(r) == len(header)]
    data: dict[str, np.ndarray] = {}
    for i, name in enumerate(header):
        data[name] = np.array([float(r[i]) if r[i] != "" else np.nan for r in rows])
    return data


def barycenter(d: dict[str, np.ndarray], vessels: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """The barycenter (6.24) of the vessels' recorded positions, per row."""
    return (np.mean([d[f"{v}_north_m"] for v in vessels], axis=0),
            np.mean([d[f"{v}_east_m"] for v in vessels], axis=0))
