"""One campaign run on a worker (a Dask worker, or anywhere): `execute_run` runs its scenario in a private
temporary folder and returns its row and track (services.studies.rows); a plant FMU of the user's
travels with the run to hosts that do not have its file."""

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
from usvcosim.contracts.scenario import Plant, Scenario
from usvcosim.services.studies.rows import obstacle_columns, route_columns, summary_row, track_of
from usvcosim.services.studies.store import RunSpec


@dataclass
class RunRecord:
    row: dict[str, Any]
    track: dict[str, np.ndarray]


def custom_fmu(spec: RunSpec) -> Path | None:
    """The path of a run's plant FMU on this machine when it is not a built-in model (None: built in)."""
    from usvcosim.fmus.build import resolve

    plant = Plant.model_validate(spec.document.get("plant", {}))  # the run's document is valid (expand)
    return None if plant.builtin else resolve(plant.fmu, plant.fmi_version, spec.source_dir)


def _with_fmu(scenario: Scenario, path: Path, contents: bytes) -> Scenario:
    """The scenario on a host where its plant FMU is not at `path` (a cluster node without the campaign
    machine's files): the shipped contents, written once per host into a cache named by their digest."""
    digest = hashlib.sha256(contents).hexdigest()
    if path.is_file() and hashlib.sha256(path.read_bytes()).hexdigest() == digest:
        return scenario
    cached = Path(tempfile.gettempdir()) / "usvcosim-fmus" / f"{digest[:16]}-{path.name}"
    if not cached.is_file():
        cached.parent.mkdir(parents=True, exist_ok=True)
        part = cached.with_name(f"{cached.name}.{os.getpid()}.part")
        part.write_bytes(contents)
        part.replace(cached)  # atomic: workers of one host may write it at once
    return scenario.model_copy(update={"plant": scenario.plant.model_copy(update={"fmu": str(cached)})})


def execute_run(spec: RunSpec, params: Scores, timeout_s: float, mode: str, fmu: bytes | None = None) -> RunRecord:
    """Run one scenario in a private temporary folder and return its row and track (on a Dask worker,
    or anywhere). `fmu`: the contents of a plant FMU that is not built in (`custom_fmu`), shipped with
    the run, used where the file is not on this host. Never raises for a failing run: the row says
    what failed."""
    import platform

    from usvcosim.services.results.timeseries import read_timeseries
    from usvcosim.services.runtime.runner import run_scenario

    row: dict[str, Any] = {"index": spec.index, "name": spec.name, "source": spec.source, "kind": spec.kind,
                           **spec.params, **spec.info}
    track: dict[str, np.ndarray] = {}
    t0 = time.perf_counter()
    try:
        scenario = spec.scenario()
        if fmu is not None and (path := custom_fmu(spec)) is not None:
            scenario = _with_fmu(scenario, path, fmu)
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
