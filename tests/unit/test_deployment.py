"""Which services share a process (contracts.scenario.Deployment, services.kinds.process_groups), and
how services in one process hand each other their messages (services.runtime.colocated).
No Zenoh: the placements are pure, and Colocated is driven by stand-in members."""

from __future__ import annotations

from pathlib import Path

import pytest

from usvcosim.contracts import topics
from usvcosim.contracts.scenario_file import load_scenario
from usvcosim.contracts.topology import split_instance
from usvcosim.services import kinds
from usvcosim.services.runtime.colocated import Colocated

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = ROOT / "scenarios" / "default.toml"


def scenario(*overrides: str):
    return load_scenario(DEFAULT, list(overrides))


def test_a_placement_serves_every_instance_once_and_observers_alone():
    for processes in ("per-service", "per-vessel", "shared"):
        s = scenario(f"deployment.processes={processes}")
        groups = kinds.process_groups(s)
        served = [i for g in groups for i in g]
        assert sorted(served) == sorted(kinds.service_instances(s)), processes
        for g in groups:
            assert all(not kinds.kind_of(i).observer for i in g) or len(g) == 1, (processes, g)
            order = kinds.service_instances(s)
            assert list(g) == sorted(g, key=order.index), g  # in step order


def test_per_vessel_puts_a_vessels_services_together_and_central_ones_alone():
    s = scenario("deployment.processes=per-vessel")
    groups = kinds.process_groups(s)
    assert ("controller@odin", "plant@odin") in groups and ("controller@frigg", "plant@frigg") in groups
    for g in groups:
        vessels = {split_instance(i)[1] for i in g}
        assert len(vessels) == 1 and (None not in vessels or len(g) == 1), g


def test_per_vessel_with_colav_per_vessel_puts_it_with_its_vessel():
    s = scenario("deployment.processes=per-vessel", "colav.placement=per-vessel")
    assert ("colav@odin", "controller@odin", "plant@odin") in kinds.process_groups(s)


def test_shared_puts_every_member_in_one_process():
    s = scenario("deployment.processes=shared")
    assert kinds.process_groups(s) == [tuple(kinds.barrier_instances(s)), ("recorder",)]


def test_per_service_is_one_process_each():
    s = scenario("deployment.processes=per-service")
    assert kinds.process_groups(s) == [(i,) for i in kinds.service_instances(s)]


@pytest.mark.parametrize("name, overrides, expected", [
    ("default.toml", [], "shared"),  # central traffic and COLAV couple the vessels every step
    ("default.toml", ["simulation.mode=realtime"], "per-vessel"),  # the radio link stays on the bus
    ("default.toml", ["colav.placement=per-vessel", "obstacles=[]"], "per-vessel"),  # nothing central left
    ("thesis-8.1-ideal.toml", [], "shared"),  # one central controller
    ("autopilot-step.toml", [], "per-vessel"),
    ("formation-route.toml", [], "per-vessel"),  # coupled only through each other's states
    ("default.toml", ["deployment.processes=per-service"], "per-service"),  # a choice is kept
])
def test_auto_shares_a_process_where_a_central_service_couples_the_vessels(name, overrides, expected):
    s = load_scenario(ROOT / "scenarios" / name, overrides)
    assert s.deployment.processes == ("auto" if not any("deployment" in o for o in overrides) else expected)
    assert kinds.placement(s) == expected
    explicit = load_scenario(ROOT / "scenarios" / name, [*overrides, f"deployment.processes={expected}"])
    assert kinds.process_groups(s) == kinds.process_groups(explicit)


def test_explicit_groups_in_step_order_and_the_rest_alone():
    s = scenario('deployment.groups=[["plant@odin", "controller@odin", "colav"]]')
    groups = kinds.process_groups(s)
    assert ("colav", "controller@odin", "plant@odin") in groups
    assert [g for g in groups if len(g) > 1] == [("colav", "controller@odin", "plant@odin")]


def test_external_services_are_in_no_group():
    s = scenario("deployment.processes=per-vessel")
    groups = kinds.process_groups(s, external=["plant@odin"])
    assert ("controller@odin",) in groups and not any("plant@odin" in g for g in groups)


@pytest.mark.parametrize("groups, external, message", [
    ('[["plant@odin", "recorder"]]', [], "deployment.groups[0]: recorder is an observer"),
    ('[["plant@odin"], ["nosuch"]]', [], "deployment.groups[1]: 'nosuch' is not a service of this scenario"),
    ('[["plant@odin"], ["controller@odin", "plant@odin"]]', [], "deployment.groups[1]: plant@odin is in "
                                                                "deployment.groups[0] already"),
    ('[["plant@odin", "plant@odin"]]', [], "deployment.groups[0]: plant@odin named twice"),
    ('[[]]', [], "deployment.groups[0]: an empty group"),
    ('[["plant@odin", "controller@odin"]]', ["plant@odin"], "deployment.groups[0]: plant@odin is external"),
])
def test_groups_that_cannot_be_are_named_by_their_key_path(groups, external, message):
    with pytest.raises(ValueError) as exc:
        kinds.process_groups(scenario(f"deployment.groups={groups}"), external)
    assert message in str(exc.value)


class Member:
    """A stand-in adapter: subscribes to `subs`; each delivery is logged and may publish again."""

    def __init__(self, group: Colocated, name: str, subs: list[str], reply: str | None, limit: int):
        self.group, self.name, self.reply, self.limit = group, name, reply, limit
        self.core = type("C", (), {"subscriptions": staticmethod(lambda: subs)})()
        self.got: list[tuple[str, int]] = []
        group.join(self)  # type: ignore[arg-type]

    def deliver(self, key: str, msg, payload: bytes, arrived_ns: int | None = None) -> None:
        self.got.append((key, msg))
        if self.reply is not None and msg < self.limit:
            self.group.route(self.reply, msg + 1, b"")
            self.group.flush()  # as _advance does: a nested flush must not recurse


def test_a_loop_of_deliveries_is_worked_off_in_order_without_recursion():
    """plant state -> controller -> command -> plant -> ...: 10,000 hand-overs deep, far beyond Python's
    recursion limit, each in publication order."""
    g = Colocated([], "r1")
    plant = Member(g, "plant", ["cmd"], "state", 10_000)
    controller = Member(g, "controller", ["state"], "cmd", 10_000)
    observer = Member(g, "other", ["state", "cmd"], None, 0)
    g.route("state", 0, b"")
    g.flush()
    assert [m for _, m in controller.got] == list(range(0, 10_001, 2))
    assert [m for _, m in plant.got] == list(range(1, 10_001, 2))
    assert observer.got == [("state" if m % 2 == 0 else "cmd", m) for m in range(10_001)]


class Stage:
    """A stand-in member on a tick: publishes its output; logs what it had when the tick reached it."""

    def __init__(self, group: Colocated, name: str, reads: str | None, log: list):
        self.group, self.name, self.reads, self.log = group, name, reads, log
        self.core = type("C", (), {"subscriptions": staticmethod(lambda: [reads] if reads else [])})()
        self.have: set[str] = set()
        group.join(self)  # type: ignore[arg-type]

    def deliver(self, key: str, msg, payload: bytes, arrived_ns: int | None = None) -> None:
        if key == topics.tick("r1"):
            self.log.append((self.name, sorted(self.have)))
            self.group.route(self.name, msg, b"")
        else:
            self.have.add(key)


def test_a_tick_reaches_each_member_in_step_order_after_what_the_one_before_published():
    """Realtime freshness within one process: COLAV's output of tick k is in before the controller's
    tick k, the controller's command before the plant's."""
    from usvcosim.contracts.messages import ClockTick, Header, encode

    log: list = []
    g = Colocated([], "r1")
    Stage(g, "colav", None, log)
    Stage(g, "controller", "colav", log)
    Stage(g, "plant", "controller", log)
    h = Header(run_id="r1", source="clock", seq=1, step=0, sim_time_s=0.0, sent_ns=1)
    payload = encode(ClockTick(header=h, mode="realtime", final_step=10, horizon=0, report_every=1))
    sample = type("S", (), {"key_expr": topics.tick("r1"),
                            "payload": type("P", (), {"to_bytes": staticmethod(lambda: payload)})()})()
    g._on_runner(sample)  # type: ignore[arg-type]
    assert log == [("colav", []), ("controller", ["colav"]), ("plant", ["controller"])]


def test_the_heap_frozen_for_a_run_is_handed_back_to_the_collector():
    """services.runtime.clocks.frozen_heap: start-up objects are out of the collector's passes while a
    run steps, and back in afterwards (a campaign's worker runs many runs in one process)."""
    import gc

    from usvcosim.services.runtime.clocks import frozen_heap

    before = gc.get_freeze_count()
    with frozen_heap():
        assert gc.get_freeze_count() > before
    assert gc.get_freeze_count() == before
    try:
        with frozen_heap():
            raise RuntimeError("a run that fails")
    except RuntimeError:
        pass
    assert gc.get_freeze_count() == before


def test_a_done_counts_for_the_services_of_its_process_only():
    """StepDone.also (realtime: one done per process): taken for services the runner started in the
    same process, never for one elsewhere; an external service's only for other external ones."""
    from usvcosim.contracts.messages import Header, StepDone
    from usvcosim.services.runtime.launcher import ServiceProcess
    from usvcosim.services.runtime.supervisor import reported_done

    vessel = ServiceProcess(("colav@odin", "controller@odin", "plant@odin"), None, Path("x.log"))  # type: ignore[arg-type]
    alone = ServiceProcess(("plant@frigg",), None, Path("y.log"))  # type: ignore[arg-type]
    procs = {i: vessel for i in vessel.instances} | {"plant@frigg": alone}

    def done(service: str, *also: str) -> StepDone:
        h = Header(run_id="r1", source=service, seq=1, step=3, sim_time_s=0.3, sent_ns=1)
        return StepDone(header=h, service=service, compute_ns=1, also=list(also))

    assert reported_done(done("colav@odin", "controller@odin", "plant@odin"), procs) == [
        "colav@odin", "controller@odin", "plant@odin"]
    assert reported_done(done("colav@odin", "plant@frigg"), procs) == ["colav@odin"]
    assert reported_done(done("plant@frigg", "plant@odin"), procs) == ["plant@frigg"]
    assert reported_done(done("hil@x", "plant@odin", "hil@y"), procs) == ["hil@x", "hil@y"]
