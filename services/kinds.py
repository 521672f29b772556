"""The registry of service kinds: the one place that knows which kinds exist, in which order they
compute within a step, which instances a scenario has of each, how each core is built, which messages
travel on the bus and which logical links a kind's inputs cross.

A kind is declared once, in its own package: `KIND = ServiceKind(...)` in its `__init__`, registered
under the entry-point group `usvcosim.service_kinds`, and its core's class (services.core.Core) says
what the bus must know of it (its messages, the keys it publishes, its stamp offset, whether it is an
observer). Everything else is derived here from those declarations: the message table `decode` uses,
the keys the router lets each instance put (`owned_keys`), the step order (`after` / `before`), and
the layer test's list of kinds. So the runtime never imports a concrete core, and another installed
package adds a kind of its own with a package and an entry point (mosaik's STARTERS table, as a
plug-in table): a kind from another package takes part in the scenarios that name it under
`[kinds.<name>]`, with that table as its settings, validated by the kind's own model.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from importlib.metadata import entry_points
from pathlib import Path

from pydantic import BaseModel

from usvcosim.contracts import messages, topics
from usvcosim.contracts.errors import InputError
from usvcosim.contracts.messages import Message
from usvcosim.contracts.overrides import ScenarioError, validate_table
from usvcosim.contracts.scenario import Scenario
from usvcosim.contracts.topics import Key
from usvcosim.contracts.topology import split_instance
from usvcosim.services.core import Core

ENTRY_POINT_GROUP = "usvcosim.service_kinds"
#: The distribution whose kinds are built in (they take part in every scenario, set in its sections).
BUILTIN_DISTRIBUTION = "usvcosim"


@dataclass(frozen=True)
class BuildContext:
    """What a builder gets to make one instance's core: its `settings` are the scenario's
    `[kinds.<name>]` table validated by the kind's `settings` model (None for a kind without one)."""

    instance: str
    vessel: str | None
    scenario: Scenario
    run_id: str
    out_dir: Path
    settings: BaseModel | None = None


def no_links(vessel: str | None, key: Key, scenario: Scenario) -> tuple[str, ...]:
    return ()


@dataclass(frozen=True)
class ServiceKind:
    """One kind of service.

    `core` is the core's class: its `kind`, `messages`, `keys_published`, `stamp_offset` and
    `observer` are the kind's. `instances(scenario)` names this kind's instances in a scenario.
    `build(ctx)` makes one instance's core. `after` / `before`: the kinds whose same-step outputs this
    kind's step reads / that read this kind's same-step outputs (the step order is worked out from
    them; observers come after every other kind). `links(vessel, key, scenario)` names the logical
    links (contracts.scenario.LINK_NAMES) a message on `key` crosses to reach this kind's instance on
    `vessel` (None: a central instance). `prepare(scenario)` runs in the runner before anything starts:
    it checks what the kind needs (the plant's FMU) and may return the scenario with resolved values
    (the FMU's path) for every process to use; it raises ValueError (or a subclass) naming the problem.
    `recorded(out_dir)` (observers that write files) counts the steps its files hold, read from disk
    once its process has ended. `settings`: the pydantic model of a plug-in kind's `[kinds.<name>]`
    table.
    """

    core: type[Core]
    instances: Callable[[Scenario], list[str]]
    build: Callable[[BuildContext], Core]
    after: tuple[str, ...] = ()
    before: tuple[str, ...] = ()
    links: Callable[[str | None, Key, Scenario], tuple[str, ...]] = no_links
    prepare: Callable[[Scenario], Scenario] | None = None
    recorded: Callable[[Path], int | None] | None = None
    settings: type[BaseModel] | None = None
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

    @property
    def package(self) -> str:
        """The module its core lives in, less the last part: the kind's package."""
        return self.core.__module__.rpartition(".")[0]


@dataclass(frozen=True)
class Registered:
    kind: ServiceKind
    distribution: str

    @property
    def builtin(self) -> bool:
        return self.distribution == BUILTIN_DISTRIBUTION


def step_order(found: Sequence[ServiceKind]) -> tuple[ServiceKind, ...]:
    """The kinds in step order: each after the kinds it names in `after` and those that name it in
    `before`, observers after every other kind, ties by name; TypeError for a cycle or an unknown name."""
    by_name = {k.name: k for k in found}
    first: dict[str, set[str]] = {k.name: set() for k in found}  # kind -> the kinds that compute before it
    for k in found:
        for other in (*k.after, *k.before):
            if other not in by_name:
                raise TypeError(f"service kind {k.name!r} orders itself against {other!r}, which is not registered")
        first[k.name] |= set(k.after)
        for other in k.before:
            first[other].add(k.name)
        if k.observer:
            first[k.name] |= {o.name for o in found if not o.observer}
    ordered: list[ServiceKind] = []
    while first:
        ready = sorted(n for n, deps in first.items() if not deps)
        if not ready:
            raise TypeError(f"service kinds ordered in a cycle: {', '.join(sorted(first))}")
        for n in ready:
            ordered.append(by_name[n])
            del first[n]
        for deps in first.values():
            deps.difference_update(ready)
    return tuple(ordered)


@cache
def registered() -> tuple[Registered, ...]:
    """Every kind of every installed package, in step order."""
    found: dict[str, Registered] = {}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        kind = ep.load()
        if not isinstance(kind, ServiceKind) or kind.name != ep.name:
            raise TypeError(f"entry point {ep.name} = {ep.value} is not the ServiceKind of kind {ep.name!r}")
        dist = ep.dist.name if ep.dist is not None else ""
        if ep.name in found and found[ep.name].kind != kind:
            raise TypeError(f"service kind {ep.name!r} is registered twice ({found[ep.name].distribution}, {dist})")
        found[ep.name] = Registered(kind, dist)
    if not found:
        raise RuntimeError(f"no service kinds registered under {ENTRY_POINT_GROUP!r}: is usvcosim installed "
                           "(pip install -e .)?")
    order = step_order([r.kind for r in found.values()])
    return tuple(found[k.name] for k in order)


def kinds() -> tuple[ServiceKind, ...]:
    """Every registered kind, in step order."""
    return tuple(r.kind for r in registered())


def builtin_kinds() -> tuple[ServiceKind, ...]:
    """The kinds of this package (the layer test's list of independent kinds)."""
    return tuple(r.kind for r in registered() if r.builtin)


def kind(name: str) -> ServiceKind:
    for k in kinds():
        if k.name == name:
            return k
    raise InputError(f"unknown service kind {name!r} (known: {', '.join(k.name for k in kinds())})")


def kind_of(instance: str) -> ServiceKind:
    return kind(split_instance(instance)[0])


def taking_part(scenario: Scenario) -> tuple[ServiceKind, ...]:
    """The kinds of a run, in step order: the built-in ones and the plug-ins its `[kinds]` names."""
    return tuple(r.kind for r in registered() if r.builtin or r.kind.name in scenario.kinds)


@cache
def message_types() -> Mapping[str, type[Message]]:
    """Topic -> message type: the runtime's protocol messages and every registered kind's. TypeError when
    two kinds claim one topic for different types."""
    table: dict[str, type[Message]] = {m.topic: m for m in messages.PROTOCOL_MESSAGES}
    owner = dict.fromkeys(table, "the runtime")
    for k in kinds():
        for m in k.core.messages:
            if table.get(m.topic, m) is not m:
                raise TypeError(f"message topic {m.topic!r}: {k.name}'s {m.__name__} and {owner[m.topic]}'s "
                                f"{table[m.topic].__name__}")
            table[m.topic], owner[m.topic] = m, k.name
    return table


def decode(topic: str, payload: bytes) -> Message:
    """A bus payload by its topic, as every receiver decodes it (contracts.messages.decode over the
    registry's message table)."""
    return messages.decode(topic, payload, message_types())


def check_kinds(scenario: Scenario) -> dict[str, BaseModel | None]:
    """Every `[kinds.<name>]` of the scenario names an installed plug-in kind and its table is valid by that
    kind's settings model: name -> the validated settings. ScenarioError naming `kinds.<name>` otherwise
    (a package installed but not yet registered, `pip install` not run again after its entry point was
    added: the kind would not exist, and the run would go on without it)."""
    by_name = {r.kind.name: r for r in registered()}
    problems: list[str] = []
    out: dict[str, BaseModel | None] = {}
    for name, table in scenario.kinds.items():
        r = by_name.get(name)
        if r is None:
            plugins = sorted(n for n, x in by_name.items() if not x.builtin)
            problems.append(f"kinds.{name}: no service kind {name!r} is installed (entry-point group "
                            f"{ENTRY_POINT_GROUP}; plug-in kinds installed: {', '.join(plugins) or 'none'}); "
                            "install its package, or reinstall it (pip install -e) after adding its entry point")
        elif r.builtin:
            problems.append(f"kinds.{name}: {name} is a built-in kind: it takes part in every run, set it in its "
                            "own section")
        elif r.kind.settings is None:
            if table:
                problems.append(f"kinds.{name}: the {name} kind takes no settings (its table must be empty)")
            out[name] = None
        else:
            try:
                out[name] = validate_table(r.kind.settings, table, f"kinds.{name}")
            except ScenarioError as exc:
                problems += exc.problems
    if problems:
        raise ScenarioError("scenario", problems)
    return out


def settings_of(k: ServiceKind, scenario: Scenario) -> BaseModel | None:
    if k.settings is None:
        return None
    return validate_table(k.settings, scenario.kinds.get(k.name), f"kinds.{k.name}")


def service_instances(scenario: Scenario) -> list[str]:
    """Every instance of the scenario, in step order of their kinds."""
    return [i for k in taking_part(scenario) for i in k.instances(scenario)]


def barrier_instances(scenario: Scenario) -> list[str]:
    """The instances the lockstep clock waits for after step 0 (all but the observers)."""
    return [i for k in taking_part(scenario) if not k.observer for i in k.instances(scenario)]


def check_group(instances: Sequence[str], scenario: Scenario, where: str = "") -> None:
    """InputError unless `instances` can share a process: services of this scenario, each once, and an
    observer only alone (it drains its queue on its own thread and paces nothing)."""
    known = service_instances(scenario)
    at = f"{where}: " if where else ""
    for i in instances:
        if i not in known:
            raise InputError(f"{at}{i!r} is not a service of this scenario (its services: {', '.join(known)})")
    dup = sorted({i for i in instances if list(instances).count(i) > 1})
    if dup:
        raise InputError(f"{at}{', '.join(dup)} named twice")
    observers = [i for i in instances if kind_of(i).observer]
    if observers and len(instances) > 1:
        raise InputError(f"{at}{observers[0]} is an observer: it runs in a process of its own")


def placement(scenario: Scenario) -> str:
    """deployment.processes with `auto` resolved, by what was measured (docs/deployment.md): in lockstep,
    a central service (no vessel of its own: traffic, a central COLAV or plant) couples every vessel
    every step, so one process for every member takes the loop off the bus (`shared`, ~3x one process
    per service in the default scenario); vessels coupled at most through each other's states
    (autopilot, formation) step in parallel (`per-vessel`, ~1.7-2.7x). In realtime, `per-vessel`: the
    fewest processes waking per tick that still carry the vessel-to-vessel (radio) link over the bus."""
    processes = scenario.deployment.processes
    if processes != "auto":
        return processes
    central = any(split_instance(i)[1] is None and not kind_of(i).observer for i in service_instances(scenario))
    return "shared" if central and scenario.simulation.mode == "lockstep" else "per-vessel"


def process_groups(scenario: Scenario, external: Sequence[str] = ()) -> list[tuple[str, ...]]:
    """The processes a distributed run starts (contracts.scenario.Deployment): each a tuple of the
    instances it serves, in step order, ordered by their first instance; external instances join by
    themselves and are in none. InputError naming the key path for groups that cannot be."""
    instances = [i for i in service_instances(scenario) if i not in external]
    dep = scenario.deployment
    if dep.groups:
        seen: dict[str, int] = {}
        for n, group in enumerate(dep.groups):
            where = f"deployment.groups[{n}]"
            if not group:
                raise InputError(f"{where}: an empty group")
            check_group(group, scenario, where)
            for i in group:
                if i in external:
                    raise InputError(f"{where}: {i} is external (--external): it joins by itself, in no group")
                if i in seen:
                    raise InputError(f"{where}: {i} is in deployment.groups[{seen[i]}] already")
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
    """Every kind's check before anything starts (the plug-ins' settings first); the scenario with
    resolved values."""
    check_kinds(scenario)
    for k in taking_part(scenario):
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
        raise InputError(f"{instance!r} is not a service of this scenario (its services: {', '.join(known)})")
    kind_name, vessel = split_instance(instance)
    k = kind(kind_name)
    return k.build(BuildContext(instance, vessel, scenario, run_id, Path(out_dir), settings_of(k, scenario)))


def order_of(core: Core) -> int:
    """A core's place in the step order."""
    return kinds().index(kind(core.kind))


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
