"""Everything a user can get wrong, checked before anything starts: `plan` (InputError and the
contracts' errors: exit 2, nothing started, nothing written). The scenario's kinds (the plant FMU
built, loaded and instantiated), the run id, the output folder, the external participants, the router
to join, the host's scheduling; what it returns, a `Plan`, is all `runner.execute` needs.
"""

from __future__ import annotations

import multiprocessing
import sys
import tempfile
import uuid
from dataclasses import dataclass
from pathlib import Path

from usvcosim.contracts import topics
from usvcosim.contracts.errors import InputError
from usvcosim.contracts.plant import PlantFmuInfo
from usvcosim.contracts.scenario import Scenario
from usvcosim.fmus.plant import describe_plant
from usvcosim.services import kinds
from usvcosim.services.runtime import netns, priority
from usvcosim.services.runtime.containers import containers
from usvcosim.services.runtime.netns import Topology
from usvcosim.services.runtime.session import (
    ROUTER_WAIT_S,
    check_endpoint,
    open_linked,
    peer_config,
    runner_on_bus,
    wait_for_router,
)

#: Files that make a folder recognisably a run's (only such a folder is cleared by --overwrite).
RUN_FILES = ("summary.json", "run.json", "scenario.json", "timeseries.csv", "recording.mcap")
# in-process, the observers in processes of their own from this many messages (steps x published
# keys): what an interpreter takes to start is repaid at ~10 us a message; measured break-evens
# (benchmarks/bench_inprocess.py) between 24,000 (autopilot, 6,000 steps, slower apart) and 42,000
# (formation-route, 7,000 steps, faster apart)
OBSERVER_PROCESS_MIN_MESSAGES = 40_000


@dataclass(frozen=True)
class Prepared:
    """A scenario checked by every kind: `resolved` is what the services load (the plant files' paths);
    `plants`, each vessel's plant as checked."""

    scenario: Scenario
    resolved: Scenario
    plants: dict[str, PlantFmuInfo]

    @property
    def plant(self) -> PlantFmuInfo:
        """The first vessel's plant."""
        return next(iter(self.plants.values()))


@dataclass(frozen=True)
class Plan:
    prep: Prepared
    out: Path
    run_id: str
    in_process: bool = False
    external: tuple[str, ...] = ()
    connect: str | None = None
    overwrite: bool = False
    groups: tuple[tuple[str, ...], ...] = ()  # the processes a distributed run starts (kinds.process_groups)
    observer_processes: bool = False  # in-process: the observers in processes of their own
    netns: bool = False  # on hosts of their own (deployment.hosts = netns)
    topology: Topology | None = None  # ... and these are they (the runner inside the shore's namespace)



def make_run_id(name: str) -> str:
    return f"{topics.safe_name(name)}-{uuid.uuid4().hex[:8]}"


def prepare(scenario: Scenario) -> Prepared:
    """Every kind's check before anything starts (the plant's FMU built if needed, checked and loaded)."""
    resolved = kinds.prepare(scenario)
    plants = {v: describe_plant(p.fmu, p, f"vessels[{i}].plant" if resolved.vessels[i].plant else "plant")
              for i, (v, p) in enumerate(resolved.plants().items())}
    return Prepared(scenario, resolved, plants)


def folder_problem(out: Path) -> str | None:
    """Why `out` cannot be an output folder (it or a parent is a file, nothing may be written where it
    would be), or None: a run's and a campaign's --out alike."""
    for parent in [out, *out.parents]:
        if parent.exists():
            if not parent.is_dir():
                return f"{parent} is a file"
            break
    probe = next((p for p in [out, *out.parents] if p.exists()), Path("."))
    try:
        with tempfile.NamedTemporaryFile(dir=probe, prefix=".usvcosim-probe-"):
            pass
    except OSError as exc:
        return f"cannot write in {probe}: {exc.strerror or exc}"
    return None


def check_output(out: Path, overwrite: bool) -> None:
    """The output folder can take a run: not a file, its parent a folder, empty (or a previous run's and
    --overwrite), writable."""
    if (problem := folder_problem(out)) is not None:
        raise InputError(f"output folder {out}: {problem}")
    if out.exists() and any(out.iterdir()):
        if not overwrite:
            raise InputError(f"output folder {out} is not empty (use --overwrite to replace the run in it)")
        if not any((out / f).exists() for f in RUN_FILES):
            raise InputError(f"output folder {out} holds no usvcosim run ({', '.join(RUN_FILES)}): "
                             "not clearing it, even with --overwrite")


def observers_apart(scenario: Scenario) -> bool:
    """Whether an in-process run is faster with its observers in processes of their own: when they take
    in enough messages to repay starting an interpreter (OBSERVER_PROCESS_MIN_MESSAGES), and this process
    may start one (a daemon, a Dask worker's, may not; its cores are the campaign's anyway)."""
    published = sum(len(keys) for keys in kinds.owned_keys(scenario, "run").values())
    return (scenario.simulation.steps * published >= OBSERVER_PROCESS_MIN_MESSAGES
            and not multiprocessing.current_process().daemon)


def plan(scenario: Scenario, out_dir: str | Path, *, in_process: bool = False, external: list[str] | None = None,
         connect: str | None = None, run_id: str | None = None, overwrite: bool = False,
         observer_processes: bool | None = None, topology: Topology | None = None) -> Plan:
    """Every check a user's input needs, before anything starts. `observer_processes` (in-process): the
    observers in processes of their own; None: when that is faster (`observers_apart`). `topology`: the hosts
    of a netns run, given to its runner inside the shore's namespace."""
    out = Path(out_dir)
    on_hosts = scenario.deployment.hosts == "netns"
    if on_hosts and (in_process or connect):
        other = "--in-process" if in_process else "--connect"
        raise InputError(f"--netns (deployment.hosts = \"netns\") cannot go with {other}: a netns run hosts its own "
                         "routers, one per host")
    if on_hosts and topology is None:
        netns.check()
    if in_process and scenario.simulation.mode != "lockstep":
        raise InputError("--in-process runs lockstep only (realtime needs real transport)")
    if in_process and (external or connect):
        raise InputError("--in-process cannot have --external services or --connect")
    try:
        rid = topics.check_run_id(run_id) if run_id else make_run_id(scenario.name)
    except InputError as exc:
        raise InputError(f"--run-id: {exc}") from None
    instances = kinds.service_instances(scenario)
    ext = sorted(set(instances) if external and "all" in external else set(external or []))
    unknown = sorted(set(ext) - set(instances))
    if unknown:
        raise InputError(f"--external {', '.join(unknown)}: not a service of this scenario ({', '.join(instances)})")
    if connect:
        try:
            check_endpoint(connect)
        except InputError as exc:
            raise InputError(f"--connect: {exc}") from None
        why = wait_for_router(connect, ROUTER_WAIT_S, lambda why: print(
            f"usvcosim: waiting for the Zenoh router at {connect} ({why}), up to {ROUTER_WAIT_S:g} s", file=sys.stderr))
        if why is not None:
            raise InputError(f"--connect: no Zenoh router answers at {connect} within {ROUTER_WAIT_S:g} s ({why})")
        with open_linked(peer_config(connect, fail_fast=True)) as session:  # a router others share
            if runner_on_bus(session, rid, 0.0):
                raise InputError(f"--run-id {rid}: a run of that id is going on at {connect} already (its "
                                 "participants would take each other's messages): choose another")
    # over hosts: the processes the compose file has (one definition), each on one host
    groups = tuple(c.instances for c in containers(scenario, ext)) if on_hosts else tuple(
        kinds.process_groups(scenario, ext))
    if not in_process:
        priority.check(scenario, [i for i in instances if i not in ext])
    check_output(out, overwrite)
    apart = in_process and (observers_apart(scenario) if observer_processes is None else observer_processes)
    return Plan(prepare(scenario), out, rid, in_process, tuple(ext), connect, overwrite, groups, apart, on_hosts,
                topology)
