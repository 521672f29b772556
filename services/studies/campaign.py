"""Campaigns: many runs of one study on Dask distributed, a LocalCluster on this machine or any running
scheduler (`dask scheduler` + `dask worker`, dask-jobqueue on Slurm/PBS, ...).

    usvcosim campaign CAMPAIGN.toml|imazu|thesis --out DIR [--workers N | --scheduler ADDR] [--resume]
    usvcosim report DIR

The campaign file is expanded into runs by services.studies.expand, every run's scenario validated
before anything starts. Each run is a pure function of its scenario: `execute_run` runs it on a
worker in a private temporary folder (in-process, or with the Zenoh services as processes on the
worker's host), works out its row (metrics, COLREGs scores, link figures) and a 1 Hz track for the
report, and returns them to this process, which alone writes DIR: the workers need no shared file
system. A run that fails or times out is a row with its reason; the campaign goes on.

DIR holds:
- campaign.json: the validated campaign and its fingerprint (what --resume checks);
- rows.jsonl: one line per finished run, appended as they finish (what --resume reads);
- tracks/NAME.npz: each run's 1 Hz track (positions of the vessels and obstacles);
- runs.parquet and runs.csv: the rows in campaign order, written at the end;
- report.html, worst/NAME.toml, failed/NAME.toml (services.studies.report).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from usvcosim.contracts.campaign import Campaign, Scores
from usvcosim.contracts.scenario import Plant, Scenario
from usvcosim.contracts.summary import RunSummary
from usvcosim.services.studies.expand import CampaignInputError, fingerprint
from usvcosim.services.studies.store import (
    RunSpec,
    read_rows,
    write_specs,
    write_tables,
)

TRACK_PERIOD_S = 1.0


# --- one run, on a worker -------------------------------------------------------------------------

@dataclass
class RunRecord:
    row: dict[str, Any]
    track: dict[str, np.ndarray]


def _r(x: float | None, nd: int = 4) -> float | None:
    return None if x is None or not math.isfinite(x) else round(float(x), nd)


def summary_row(s: RunSummary, scenario: Scenario) -> dict[str, Any]:
    """The run-level columns of a summary: how it ended, path, formation, obstacles, links."""
    row: dict[str, Any] = {
        "completed": s.completed, "steps": s.steps, "sim_time_s": s.sim_time_s,
        "failed_service": s.failure.service if s.failure else None,
        "failure": s.failure.reason if s.failure else None,
        "timed_out": bool(s.failure and s.failure.service == "runner" and s.failure.reason.startswith("timed out")),
        "collision": s.collision, "collisions": len(s.collisions or []),
        "collision_parts": ",".join(sorted({c.part for c in s.collisions or []})) or None,
    }
    if s.path is not None:
        row["max_cross_track_error_m"] = s.path.max_cross_track_error_m
    if s.formation is not None:
        row["max_formation_error_m"] = s.formation.max_formation_error_m
        row["final_formation_error_m"] = s.formation.final_formation_error_m
        row["min_inter_vessel_distance_m"] = s.formation.min_inter_vessel_distance_m
        row["vessels_touched_t_s"] = s.formation.vessels_touched_t_s
    obstacles = s.obstacles or {}
    if obstacles:
        row["min_clearance_m"] = min(o.min_clearance_m for o in obstacles.values())
        row["critical_mode"] = any(o.critical_mode for o in obstacles.values())
    for name, link in (s.links or {}).items():
        row.update({f"link.{name}.messages": link.messages, f"link.{name}.dropped": link.dropped,
                    f"link.{name}.loss_ratio": link.loss_ratio, f"link.{name}.latency_p50_ms": link.latency_p50_ms,
                    f"link.{name}.latency_p99_ms": link.latency_p99_ms})
    turns = {n: [e.turn for e in svc.encounters or []] for n, svc in s.services.items() if n.startswith("colav")}
    if turns:
        row["colav_turns"] = json.dumps(turns, sort_keys=True)
        row["same_turn"] = len({tuple(t) for t in turns.values()}) <= 1
    return row


def obstacle_columns(s: RunSummary, scenario: Scenario, d: dict[str, np.ndarray] | None,
                     params: Scores) -> dict[str, Any]:
    """Per obstacle i (scenario order) the columns o{i}.*: clearance, COLAV's role / turn / critical mode /
    CA time, the evaluator's role and COLREGs scores."""
    from usvcosim.services.results.scores import run_scores

    scores = run_scores(d, scenario, params) if d is not None else {}
    row: dict[str, Any] = {}
    rule_scores = []
    for i, o in enumerate(scenario.obstacles):
        p = f"o{i}."
        row[p + "name"] = o.name
        summary = (s.obstacles or {}).get(o.name)
        if summary is not None:
            row.update({p + "min_clearance_m": summary.min_clearance_m, p + "t_min_clearance_s":
                        summary.time_of_min_clearance_s, p + "nearest_part": summary.nearest_part,
                        p + "colav_role": summary.colregs, p + "turn": summary.turn,
                        p + "critical_mode": summary.critical_mode,
                        p + "ca_time_s": _r(sum(b - a for a, b in summary.ca_intervals_s), 3)})
        if o.name in scores:
            score, p05 = scores[o.name]
            row[p + "clearance_p05_m"] = _r(p05)
            for key, value in score.as_dict().items():
                row[p + key] = _r(value) if isinstance(value, float) else value
            if score.rule is not None:
                rule_scores.append(score.rule)
        row[p + "speed_mps"] = o.speed_mps
    if rule_scores:
        row["score_min"] = _r(min(rule_scores))
        row["score_mean"] = _r(sum(rule_scores) / len(rule_scores))
    return row


def track_of(d: dict[str, np.ndarray], scenario: Scenario, step_s: float) -> dict[str, np.ndarray]:
    """Every TRACK_PERIOD_S: t and the positions of the vessels and obstacles (float32)."""
    every = max(1, round(TRACK_PERIOD_S / step_s))
    names = ["t_s"] + [f"{v.name}_{a}" for v in scenario.vessels for a in ("north_m", "east_m")]
    names += [f"{o.name}_{a}" for o in scenario.obstacles for a in ("north_m", "east_m")]
    return {n: d[n][::every].astype(np.float32) for n in names if n in d}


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
        if d is not None and len(d["t_s"]):
            track = track_of(d, scenario, scenario.simulation.step_s)
        row["steps_per_s"] = s.timing.steps_per_s
    except Exception as exc:  # a run must never stop the campaign: its row says why it failed
        row.update(completed=False, failed_service="campaign", failure=f"{type(exc).__name__}: {exc}",
                   timed_out=False)
    row["wall_time_s"] = round(time.perf_counter() - t0, 3)
    row["worker"] = f"{platform.node()}:{os.getpid()}"
    return RunRecord(row, track)


# --- the campaign, on a cluster ---------------------------------------------------------------------

@dataclass
class CampaignResult:
    out: Path
    rows: list[dict[str, Any]]
    wall_s: float
    ran: int
    skipped: int
    workers: int
    dashboard: str | None

    @property
    def failed(self) -> list[dict[str, Any]]:
        return [r for r in self.rows if not r.get("completed")]


def check_out_dir(out: Path, c: Campaign, resume: bool, overwrite: bool) -> None:
    """Whether `out` may take this campaign; changes nothing (`--overwrite` clears it once the campaign
    has its cluster: a scheduler that cannot be reached loses nothing)."""
    from usvcosim.services.runtime.preflight import folder_problem

    if (problem := folder_problem(out)) is not None:
        raise CampaignInputError(f"--out {out}: {problem}")
    meta = out / "campaign.json"
    if meta.exists():
        if overwrite:
            return
        if not resume:
            raise CampaignInputError(f"--out {out}: holds a campaign already (--resume to continue it, "
                                     "--overwrite to start again)")
        try:
            old = json.loads(meta.read_text()).get("fingerprint")
        except (OSError, json.JSONDecodeError):
            old = None
        if old != fingerprint(c):
            raise CampaignInputError(f"--resume: {out} holds a different campaign (the file or its built-in "
                                     "changed); use another --out or --overwrite")
    elif out.exists() and any(out.iterdir()) and not overwrite:
        raise CampaignInputError(f"--out {out}: exists and is not a campaign folder; choose another")


def _clear_out_dir(out: Path) -> None:
    """What a campaign wrote into `out` (--overwrite)."""
    for child in ("rows.jsonl", "specs.jsonl", "campaign.json", "runs.parquet", "runs.csv", "report.html"):
        (out / child).unlink(missing_ok=True)
    for sub in ("tracks", "worst", "failed"):
        shutil.rmtree(out / sub, ignore_errors=True)


def _client(workers: int | None, scheduler: str | None) -> tuple[Any, Any]:
    """(client, cluster): a LocalCluster of `workers` single-threaded processes, or the scheduler's."""
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout="10s"), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise CampaignInputError(f"--scheduler {scheduler}: cannot reach it ({exc})") from None
    n = workers or os.cpu_count() or 1
    with _workers_ignore_ctrl_c():
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0",
                               silence_logs=40)
    return Client(cluster), cluster


@contextmanager
def _workers_ignore_ctrl_c() -> Iterator[None]:
    """SIGINT ignored while the LocalCluster starts its worker processes, which keep that (an ignored
    signal stays ignored across exec, and Python then installs no handler for it). A Ctrl-C reaches the
    terminal's whole process group: each worker printed its traceback before the campaign, which
    handles it (keeps what finished, closes the cluster), could say `interrupted`."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def run_campaign(c: Campaign, runs: list[RunSpec], out: Path, *, workers: int | None = None,
                 scheduler: str | None = None, resume: bool = False, overwrite: bool = False,
                 show: Callable[[str], None] | None = None, progress: bool = True,
                 retry_failed: bool = False) -> CampaignResult:
    """Run every run not yet in DIR on the cluster, appending rows as they finish; then runs.parquet,
    runs.csv and the report."""
    from distributed import as_completed

    check_out_dir(out, c, resume, overwrite)
    done = read_rows(out) if resume and not overwrite else {}
    if retry_failed:
        done = {k: v for k, v in done.items() if v.get("completed")}
    todo = [r for r in runs if r.name not in done]
    say = show or (lambda msg: print(msg, file=sys.stderr))
    t0 = time.perf_counter()
    dashboard = None
    n_workers = 0
    interrupted: KeyboardInterrupt | None = None
    client, cluster = _client(workers, scheduler) if todo else (None, None)  # before anything is written
    try:
        if overwrite:
            _clear_out_dir(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "tracks").mkdir(exist_ok=True)
        (out / "campaign.json").write_text(json.dumps({"fingerprint": fingerprint(c),
                                                       "campaign": c.model_dump(mode="json")}, indent=2) + "\n")
        write_specs(out, runs)
        if client is not None:
            dashboard = client.dashboard_link
            n_workers = len(client.scheduler_info(n_workers=-1).get("workers", {}))
            say(f"usvcosim: campaign {c.name}: {len(todo)} runs on {n_workers} Dask workers"
                f"{f' ({len(done)} already done)' if done else ''}; dashboard {dashboard}")
            # a plant FMU of the user's goes with the runs, once to every worker: no shared file system
            fmus = [custom_fmu(r) for r in todo]
            shipped = {p: client.scatter(p.read_bytes(), broadcast=True) for p in set(fmus) if p is not None}
            futures = [client.submit(execute_run, r, c.scores, c.timeout_s, c.mode, shipped.get(p) if p else None,
                                     key=f"run-{r.index}-{r.name}", pure=False)
                       for r, p in zip(todo, fmus, strict=True)]
            by_key = {f.key: r for f, r in zip(futures, todo, strict=True)}
            with open(out / "rows.jsonl", "a") as rows_file, _Progress(len(todo), progress, client) as bar:
                for future in as_completed(futures):
                    spec = by_key[future.key]
                    try:
                        record: RunRecord = future.result()
                    except Exception as exc:  # the worker died under it (KilledWorker) or it could not be sent
                        record = RunRecord({"index": spec.index, "name": spec.name, "source": spec.source,
                                            "kind": spec.kind, **spec.params, **spec.info, "completed": False,
                                            "failed_service": "dask", "failure": f"{type(exc).__name__}: {exc}",
                                            "timed_out": False}, {})
                    if record.track:
                        np.savez_compressed(out / "tracks" / f"{spec.name}.npz", **record.track)
                    rows_file.write(json.dumps(record.row, sort_keys=True) + "\n")
                    rows_file.flush()
                    done[spec.name] = record.row
                    bar.advance(bool(record.row.get("completed")))
                    future.release()
    except KeyboardInterrupt as exc:  # keep what is done: the tables and the report of those rows
        interrupted = exc
        say("usvcosim: interrupted; the finished runs are kept (--resume continues)")
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    wall = time.perf_counter() - t0
    rows = [done[r.name] for r in runs if r.name in done]
    write_tables(out, rows)
    _write_meta(out, c, len(runs), len(todo), wall, n_workers, scheduler)
    from usvcosim.services.studies.report import write_report

    write_report(out, runs=runs)
    if interrupted is not None:
        raise interrupted
    return CampaignResult(out, rows, wall, len(todo), len(runs) - len(todo), n_workers, dashboard)


def _write_meta(out: Path, c: Campaign, total: int, ran: int, wall: float, workers: int,
                scheduler: str | None) -> None:
    meta = json.loads((out / "campaign.json").read_text())
    meta["last"] = {"runs": total, "ran": ran, "wall_s": round(wall, 2), "workers": workers,
                    "runs_per_min": round(60.0 * ran / wall, 2) if ran and wall > 0 else None,
                    "scheduler": scheduler or "LocalCluster"}
    (out / "campaign.json").write_text(json.dumps(meta, indent=2) + "\n")


class _Progress:
    """A rich progress bar: done / failed / running; a line per 10 % without a terminal."""

    def __init__(self, total: int, enabled: bool, client: Any):
        self.total, self.enabled, self.client = total, enabled, client
        self.ok = self.bad = 0
        self._last_poll = 0.0
        self._running = 0

    def __enter__(self) -> _Progress:
        if self.enabled:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self._bar = Progress(TextColumn("[bold]campaign"), BarColumn(), MofNCompleteColumn(),
                                 TextColumn("{task.fields[status]}"), TimeElapsedColumn(),
                                 transient=False, console=None)
            self._bar.__enter__()
            self._task = self._bar.add_task("runs", total=self.total, status=self._status())
        return self

    def _status(self) -> str:
        return f"done {self.ok}  failed {self.bad}  running {self._running}"

    def advance(self, ok: bool) -> None:
        self.ok += ok
        self.bad += not ok
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self._last_poll > 0.5:
            self._last_poll = now
            try:
                self._running = sum(len(v) for v in self.client.processing().values())
            except Exception:  # the dashboard figure is best effort
                pass
        self._bar.update(self._task, advance=1, status=self._status())

    def __exit__(self, *exc: Any) -> None:
        if self.enabled:
            self._running = 0
            self._bar.update(self._task, status=self._status())
            self._bar.__exit__(*exc)
