"""Read timeseries.csv (columns: contracts.timeseries) into one float array per column (NaN where empty)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from usvcosim.contracts.timeseries import whole_rows


def read_timeseries(path: str | Path) -> dict[str, np.ndarray]:
    """Every whole row (contracts.timeseries.whole_rows: a last row cut short by a crash or a full disk
    is left out), one float64 array per column, NaN where a field is empty.

    Parsed by Arrow's CSV reader (C++, correctly rounded like float(): the same bits, ~8x faster than
    float() per field, which was ~10 % of a campaign run's wall time, read twice per run)."""
    header, rows = whole_rows(Path(path).read_bytes())
    if not header:
        raise ValueError(f"{path}: no header row")
    if not rows:
        return {name: np.empty(0) for name in header}
    table = pacsv.read_csv(
        pa.py_buffer(b"\n".join(rows)),
        read_options=pacsv.ReadOptions(column_names=header, use_threads=False),
        convert_options=pacsv.ConvertOptions(column_types=dict.fromkeys(header, pa.float64()), null_values=[""],
                                             strings_can_be_null=False))
    return {name: table.column(name).to_numpy() for name in header}


def barycenter(d: dict[str, np.ndarray], vessels: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """The barycenter (6.24) of the vessels' recorded positions, per row."""
    return (np.mean([d[f"{v}_north_m"] for v in vessels], axis=0),
            np.mean([d[f"{v}_east_m"] for v in vessels], axis=0))
