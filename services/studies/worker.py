"""One campaign run on a worker (a Dask worker, or anywhere): `execute_run` runs its scenario in a private
temporary folder and returns its row and track (services.studies.rows); the user's plant files (FMUs,
SSPs) travel with the run to hosts that do not have them."""

from __future__ import annotations

import hashlib
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from usvcosim.contracts.campaign import Scores
from usvcosim.contracts.plant import builtin_fmu
from usvcosim.contracts.scenario import Scenario
from usvcosim.services.studies.rows import obstacle_columns, route_columns, summary_row, track_of
from usvcosim.services.studies.store import RunSpec


@dataclass
class RunRecord:
    row: dict[str, Any]
    track: dict[str, np.ndarray]


def custom_plants(spec: RunSpec) -> dict[str, Path]:
    """The paths on this machine of a run's plant files that are not built in (FMUs, SSPs), by the key path
    of the table that names each (`plant`, `vessels[i].plant`)."""
    from usvcosim.contracts.scenario_file import plant_tables
    from usvcosim.fmus.build import resolve

    out = {}
    for key, table in plant_tables(spec.document).items():  # the run's document is valid (expand)
        fmu = table.get("fmu")
        if isinstance(fmu, str) and not builtin_fmu(fmu):
            out[key] = resolve(fmu, int(table.get("fmi_version", 2)), spec.source_dir)
    return out


def _with_plants(scenario: Scenario, paths: dict[str, Path], contents: dict[str, bytes]) -> Scenario:
    """The scenario on a host where its plant files are not at `paths` (a cluster node without the campaign
    machine's files): the shipped contents, written once per host into a cache named by their digest."""
    local: dict[str, str] = {}
    for key, path in paths.items():
        data = contents.get(key)
        if data is None:
            continue
        digest = hashlib.sha256(data).hexdigest()
        if path.is_file() and hashlib.sha256(path.read_bytes()).hexdigest() == digest:
            continue
        cached = Path(tempfile.gettempdir()) / "usvcosim-fmus" / f"{digest[:16]}-{path.name}"
        if not cached.is_file():
            cached.parent.mkdir(parents=True, exist_ok=True)
            part = cached.with_name(f"{cached.name}.{os.getpid()}.part")
            part.write_bytes(data)
            part.replace(cached)  # atomic: workers of one host may write it at once
        local[key] = str(cached)
    if not local:
        return scenario
    plant = scenario.plant.model_copy(update={"fmu": local["plant"]}) if "plant" in local else scenario.plant
    vessels = [v.model_copy(update={"plant": v.plant.model_copy(update={"fmu": local[f"vessels[{i}].plant"]})})
               if f"vessels[{i}].plant" in local and v.plant is not None else v for i, v in enumerate(scenario.vessels)]
    return scenario.model_copy(update={"plant": plant, "vessels": vessels})


def execute_run(spec: RunSpec, params: Scores, timeout_s: float, mode: str,
                plants: dict[str, bytes] | None = None) -> RunRecord:
    """Run one scenario in a private temporary folder and return its row and track (on a Dask worker,
    or anywhere). `plants`: the contents of its plant files that are not built in (`custom_plants`, by key
    path), shipped with the run, used where a file is not on this host. Never raises for a failing run: the
    row says what failed."""
    import platform

    from usvcosim.services.results.timeseries import read_timeseries
    from usvcosim.services.runtime.runner import run_scenario

    row: dict[str, Any] = {"index": spec.index, "name": spec.name, "source": spec.source, "kind": spec.kind,
                           **spec.params, **spec.info}
    track: dict[str, np.ndarray] = {}
    t0 = time.perf_counter()
    try:
        scenario = spec.scenario()
        if plants:
            scenario = _with_plants(scenario, custom_plants(spec), plants)
        with tempfile.TemporaryDirectory(prefix="usvcosim-campaign-") as tmp:
            # the recorder inline: the campaign's workers already keep every core busy with runs
            result = run_scenario(scenario, Path(tmp) / "run", in_process=mode == "in-process", plots=False,
                                  timeout_s=timeout_s, observer_processes=False)
            s = result.summary
            csv = Path(tmp) / "run" / "timeseries.csv"
            d = read_timeseries(csv) if csv.exists() else None
        row.update(summary_row(s, scenario))
        row.update(obstacle_columns(s, scenario, d, params))
        if d is not None:
            row.update(route_columns(d, scenario))
        if d is not None and len(d["t_s"]):
            track = track_of(d, scenario, scenario.simulation.step_s)
        row["steps_per_s"] = s.timing.steps_per_s
    except Exception as exc:  # a run must never stop the campaign: its row says why it failed
        row.update(completed=False, failed_service="campaign", failure=f"{type(exc).__name__}: {exc}",
                   timed_out=False)
    row["wall_time_s"] = round(time.perf_counter() - t0, 3)
    row["worker"] = f"{platform.node()}:{os.getpid()}"
    return RunRecord(row, track)
