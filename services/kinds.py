"""The registry of service kinds: the one place that knows which kinds exist, in which order they
compute within a step, which instances a scenario has of each, how each core is built and which
logical links its inputs cross.

Each service package declares its kind (`KIND = ServiceKind(...)` in its `__init__`) and registers
it under the entry-point group `usvcosim.service_kinds` (pyproject.toml); the registry loads them
on first use. So the runtime never imports a concrete core, and another installed package can add
a kind of its own (mosaik's STARTERS table, as a plugin table).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cache
from importlib.metadata import entry_points
from pathlib import Path

from usvcosim.contracts import topics
from usvcosim.contracts.scenario import Scenario
from usvcosim.contracts.topics import Key
from usvcosim.contracts.topology import split_instance
from usvcosim.services.core import Core

ENTRY_POINT_GROUP = "usvcosim.service_kinds"


@dataclass(frozen=True)
class BuildContext:
    """What a builder gets to make one instance's core."""

    instance: str
    vessel: str | None
    scenario: Scenario
    run_id: str
    out_dir: Path


def no_links(vessel: str | None, key: Key, scenario: Scenario) -> tuple[str, ...]:
    return ()


@dataclass(frozen=True)
class ServiceKind:
    """One kind of service.

    `core` is the core's class: its `kind`, `stamp_offset` and `observer` are the kind's. `order`
    places the kind within a step (lower computes first). `instances(scenario)` names this kind's
    instances in a scenario. `build(ctx)` makes one instance's core. `links(vessel, key, scenario)`
    names the logical links (contracts.scenario.LINK_NAMES) a message on `key` crosses to reach
    this kind's instance on `vessel` (None: a central instance). `prepare(scenario)` runs in the
    runner before anything starts: it checks what the kind needs (the plant's FMU) and may return
    the scenario with resolved values (the FMU's path) for every process to use; it raises
    ValueError (or a subclass) naming the problem. `recorded(out_dir)` (observers that write files)
    counts the steps its files hold, read from disk once its process has ended: when it could not
    report how it ended, the summary says what the files hold, not its last status.
    """

    core: type[Core]
    order: int
    instances: Callable[[Scenario], list[str]]
    build: Callable[[BuildContext], Core]
    links: Callable[[str | None, Key, Scenario], tuple[str, ...]] = no_links
    prepare: Callable[[Scenario], Scenario] | None = None
    recorded: Callable[[Path], int | None] | None = None
    description: str = field(default="", compare=False)

    @property
    def name(self) -> str:
        return self.core.kind

    @property
    def observer(self) -> bool:
        return self.core.observer

    @property
    def stamp_offset(self) -> int:
        return self.core.stamp_offset


@cache
def kinds() -> tuple[ServiceKind, ...]:
    """Every registered kind, in step order."""
    found = []
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        kind = ep.load()
        if not isinstance(kind, ServiceKind) or kind.name != ep.name:
            raise TypeError(f"entry point {ep.name} = {ep.value} is not the ServiceKind of kind {ep.name!r}")
        found.append(kind)
    if not found:
        raise RuntimeError(f"no service kinds registered under {ENTRY_POINT_GROUP!r}: is usvcosim installed "
                           "(pip install -e .)?")
    return tuple(sorted(found, key=lambda k: (k.order, k.name)))


def kind(name: str) -> ServiceKind:
    for k in kinds():
        if k.name == name:
            return k
    raise ValueError(f"unknown service kind {name!r} (known: {', '.join(k.name for k in kinds())})")


def kind_of(instance: str) -> ServiceKind:
    return kind(split_instance(instance)[0])


def service_instances(scenario: Scenario) -> list[str]:
    """Every instance of the scenario, in step order of their kinds."""
    return [i for k in kinds() for i in k.instances(scenario)]


def barrier_instances(scenario: Scenario) -> list[str]:
    """The instances the lockstep clock waits for after step 0 (all but the observers)."""
    return [i for k in kinds() if not k.observer for i in k.instances(scenario)]


def check_group(instances: Sequence[str], scenario: Scenario, where: str = "") -> None:
    """ValueError unless `instances` can share a process: services of this scenario, each once, and an
    observer only alone (it drains its queue on its own thread and paces nothing)."""
    known = service_instances(scenario)
    at = f"{where}: " if where else ""
    for i in instances:
        if i not in known:
            raise ValueError(f"{at}{i!r} is not a service of this scenario (its services: {', '.join(known)})")
    dup = sorted({i for i in instances if list(instances).count(i) > 1})
    if dup:
        raise ValueError(f"{at}{', '.join(dup)} named twice")
    observers = [i for i in instances if kind_of(i).observer]
    if observers and len(instances) > 1:
        raise ValueError(f"{at}{observers[0]} is an observer: it runs in a process of its own")


def placement(scenario: Scenario) -> str:
    """deployment.processes with `auto` resolved, by what was measured (README, "Which services share a
    process"): in lockstep, a central service (no vessel of its own: traffic, a central COLAV or plant)
    couples every vessel every step, so one process for every member takes the loop off the bus
    (`shared`, ~3x one process per service in the default scenario); vessels coupled at most through
    each other's states (autopilot, formation) step in parallel (`per-vessel`, ~1.7-2.7x). In realtime,
    `per-vessel`: the fewest processes waking per tick that still carry the vessel-to-vessel (radio)
    link over the bus."""
    processes = scenario.deployment.processes
    if processes != "auto":
        return processes
    central = any(split_instance(i)[1] is None and not kind_of(i).observer for i in service_instances(scenario))
    return "shared" if central and scenario.simulation.mode == "lockstep" else "per-vessel"


def process_groups(scenario: Scenario, external: Sequence[str] = ()) -> list[tuple[str, ...]]:
    """The processes a distributed run starts (contracts.scenario.Deployment): each a tuple of the
    instances it serves, in step order, ordered by their first instance; external instances join by
    themselves and are in none. ValueError naming the key path for groups that cannot be."""
    instances = [i for i in service_instances(scenario) if i not in external]
    dep = scenario.deployment
    if dep.groups:
        seen: dict[str, int] = {}
        for n, group in enumerate(dep.groups):
            where = f"deployment.groups[{n}]"
            if not group:
                raise ValueError(f"{where}: an empty group")
            check_group(group, scenario, where)
            for i in group:
                if i in external:
                    raise ValueError(f"{where}: {i} is external (--external): it joins by itself, in no group")
                if i in seen:
                    raise ValueError(f"{where}: {i} is in deployment.groups[{seen[i]}] already")
                seen[i] = n
        placed = [tuple(i for i in instances if i in group) for group in dep.groups]
        placed += [(i,) for i in instances if i not in seen]
    else:
        processes = placement(scenario)

        def place(i: str) -> str:
            if kind_of(i).observer or processes == "per-service":
                return i
            if processes == "shared":
                return ""
            vessel = split_instance(i)[1]
            return i if vessel is None else f"@{vessel}"

        by: dict[str, list[str]] = {}
        for i in instances:
            by.setdefault(place(i), []).append(i)
        placed = [tuple(g) for g in by.values()]
    order = {i: n for n, i in enumerate(instances)}
    return sorted(placed, key=lambda g: order[g[0]])


def owned_keys(scenario: Scenario, run_id: str) -> dict[str, list[str]]:
    """Every instance and the keys it publishes on (what the router lets it put)."""
    out = {}
    for i in service_instances(scenario):
        kind_name, vessel = split_instance(i)
        out[i] = kind(kind_name).core.keys_published(scenario, run_id, vessel)
    return out


def owners(scenario: Scenario, run_id: str) -> dict[str, str]:
    """Key -> the instance whose messages it carries (header.source must say so): every published key,
    and each instance's done, status and telemetry; the clock's ticks and deadline misses, the runner's
    control and clock offsets."""
    out = {key: i for i, keys in owned_keys(scenario, run_id).items() for key in keys}
    for i in service_instances(scenario):
        out[topics.done(run_id, i)] = i
        out[topics.status(run_id, i)] = i
        out[topics.telemetry(run_id, i)] = i
    out[topics.tick(run_id)] = out[topics.deadline_miss(run_id)] = "clock"
    out[topics.control(run_id)] = out[topics.clock_offset(run_id)] = "runner"
    return out


def prepare(scenario: Scenario) -> Scenario:
    """Every kind's check before anything starts; the scenario with resolved values."""
    for k in kinds():
        if k.prepare is not None and k.instances(scenario):
            scenario = k.prepare(scenario)
    return scenario


def link_names(receiver: str, key: Key, scenario: Scenario) -> tuple[str, ...]:
    """The logical link(s) a message on `key` crosses to reach `receiver` (empty: none)."""
    kind_name, vessel = split_instance(receiver)
    return kind(kind_name).links(vessel, key, scenario)


def build_core(instance: str, scenario: Scenario, run_id: str, out_dir: str | Path) -> Core:
    """The core of one service instance of this scenario."""
    known = service_instances(scenario)
    if instance not in known:
        raise ValueError(f"{instance!r} is not a service of this scenario (its services: {', '.join(known)})")
    kind_name, vessel = split_instance(instance)
    return kind(kind_name).build(BuildContext(instance, vessel, scenario, run_id, Path(out_dir)))


def order_of(core: Core) -> int:
    return kind(core.kind).order


def sort_cores(cores: list[Core]) -> list[Core]:
    return sorted(cores, key=order_of)


def check_schedule(cores: list[Core], steps_to_check: int = 2) -> None:
    """Raise ValueError if a same-step need could deadlock: a core may only need a stamp that a kind
    earlier in the step order produces in the same step, or that any kind produced in an earlier step."""
    producers: dict[str, Core] = {}
    for core in cores:
        for key in core.publications():
            producers[key] = core
    for core in cores:
        for k in range(1, 1 + steps_to_check):
            for need in core.needs(k):
                src = producers.get(need.key)
                if src is None:
                    raise ValueError(f"{core.instance} needs {need.key}, which no service publishes")
                produced_in = need.stamp - src.stamp_offset
                if produced_in > k or (produced_in == k and order_of(src) >= order_of(core)):
                    raise ValueError(f"{core.instance} needs {need.key} stamped {need.stamp} in step {k}, "
                                     f"but {src.instance} produces it in step {produced_in} "
                                     "at or after it in the step order")
