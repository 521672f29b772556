"""The recorder service kind: an observer that writes timeseries.csv and recording.mcap."""

from __future__ import annotations

from pathlib import Path

from usvcosim.contracts.scenario import Scenario
from usvcosim.contracts.timeseries import timeseries_columns
from usvcosim.services.kinds import BuildContext, ServiceKind
from usvcosim.services.recorder.core import RecorderCore
from usvcosim.services.recorder.writer import RecordingWriter, count_rows


def instances(scenario: Scenario) -> list[str]:
    return ["recorder"]


def build(ctx: BuildContext) -> RecorderCore:
    """The recorder's files are opened here, in the run's output folder."""
    writer = RecordingWriter(ctx.out_dir, timeseries_columns(ctx.scenario),
                             {"run_id": ctx.run_id, "scenario": ctx.scenario.name}, mcap=ctx.scenario.output.mcap)
    return RecorderCore(ctx.scenario, ctx.run_id, writer, ctx.instance)


def recorded(out_dir: Path) -> int | None:
    """The whole rows of its timeseries.csv (one per step), or None without one."""
    csv = out_dir / "timeseries.csv"
    return count_rows(csv) if csv.exists() else None


KIND = ServiceKind(core=RecorderCore, instances=instances, build=build, recorded=recorded,
                   description="timeseries.csv and recording.mcap (an observer)")
