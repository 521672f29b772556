"""`usvcosim ssp run`: any SSP stepped open-loop by the plant's master (fmus.system), every component output
written each step - the master's own check on systems this project did not write, and what a user wants to
see of a system before plugging it in as a plant.

    usvcosim ssp run FILE.ssp|BUILT-IN --step H --duration T --out DIR [--substeps N] [--algorithm A]

`DIR/timeseries.csv`: `t_s`, then `<component>.<variable>` for every Real output of every component, a row per
step from t = 0 (floats as repr() writes them); `DIR/summary.json` (contracts.summary.SspRunSummary). The
system's inputs keep their start values (the SSP's parameter bindings, the FMUs' own).
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from pathlib import Path

from usvcosim.contracts.plant import REAL_TYPES
from usvcosim.contracts.summary import SspComponent, SspRunSummary
from usvcosim.fmus.instance import FmuError
from usvcosim.fmus.system import System, UnzippedSsp


def ssp_outputs(ssp: UnzippedSsp) -> list[str]:
    """Every Real output of every component, as `component.variable`, in the SSD's order."""
    return [f"{comp}.{v.name}" for comp, d in ssp.flat.descriptions.items() for v in d.variables.values()
            if v.causality == "output" and v.type in REAL_TYPES]


def run_ssp(path: str, given: str, step_s: float, duration_s: float, out: Path, substeps: int = 1,
            algorithm: str = "jacobi", order: tuple[str, ...] = (), parameters: Mapping[str, float] | None = None
            ) -> SspRunSummary:
    """Step the SSP at `path` for `duration_s` in steps of `step_s`; write timeseries.csv and summary.json into
    `out` (made if missing). An FMU failing mid-run ends the run: summary.json says so, the rows so far stay."""
    steps = int(round(duration_s / step_s))
    out.mkdir(parents=True, exist_ok=True)
    ssp = UnzippedSsp.open(path)
    flat = ssp.flat
    columns = ssp_outputs(ssp)
    failure, done = None, 0
    t0 = time.perf_counter()
    try:
        system = System(ssp, flat.name, dict(parameters or {}), [], columns, substeps, algorithm, order)
        try:
            with open(out / "timeseries.csv", "w") as f:
                f.write(",".join(["t_s", *columns]) + "\n")
                f.write(",".join([repr(0.0), *map(repr, system.outputs)]) + "\n")
                for k in range(1, steps + 1):
                    try:
                        system.step(step_s)
                    except FmuError as exc:
                        failure = str(exc)
                        break
                    done = k
                    f.write(",".join([repr(round(k * step_s, 9)), *map(repr, system.outputs)]) + "\n")
        finally:
            system.close()
    finally:
        ssp.close()
    summary = SspRunSummary(
        ssp=given, path=path, system=flat.name, ssp_version=flat.version,
        components=[SspComponent(name=c, source=flat.components[c], fmi_version=d.fmi_version,
                                 model_name=d.model_name) for c, d in flat.descriptions.items()],
        step_s=step_s, substeps=substeps, algorithm=algorithm,
        order=list(order), steps=done, sim_time_s=round(done * step_s, 9),
        wall_time_s=round(time.perf_counter() - t0, 4), columns=len(columns) + 1,
        completed=failure is None and done == steps, failure=failure, notes=flat.notes)
    part = out / "summary.json.part"
    part.write_text(json.dumps(summary.model_dump(mode="json"), indent=2) + "\n")
    part.replace(out / "summary.json")
    return summary
