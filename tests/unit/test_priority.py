"""deployment.realtime_priority: which processes of a run take SCHED_FIFO, that every thread of such a
process (Zenoh's, started after it) runs under it, and that a priority the host does not allow is the
user's mistake before anything starts."""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from pathlib import Path
from typing import Any

import pytest
from procs import in_spawned

from usvcosim.contracts.errors import InputError
from usvcosim.contracts.overrides import ScenarioError
from usvcosim.contracts.scenario_file import load_scenario
from usvcosim.services import kinds
from usvcosim.services.runtime import preflight, priority

ROOT = Path(__file__).resolve().parents[2]
GIVE_WAY = ROOT / "scenarios" / "thesis" / "give-way.toml"
VESSEL = ["plant@odin", "controller@odin", "colav@odin"]


def scenario(*sets: str):
    return load_scenario(GIVE_WAY, ['simulation.mode="realtime"', 'colav.placement="per-vessel"', *sets])


@pytest.mark.parametrize("setting, may, instances, expected", [
    ('"auto"', True, VESSEL, priority.AUTO_PRIORITY),
    ('"auto"', False, VESSEL, 0),                      # the host does not allow it: normal scheduling
    ('"auto"', True, ["recorder"], 0),                 # an observer never
    ('"auto"', True, ["traffic"], priority.AUTO_PRIORITY),
    ("0", True, VESSEL, 0),                            # never
    ("35", True, VESSEL, 35),
    ("35", False, VESSEL, 35),                         # asked for: the process tries, and says when refused
])
def test_which_processes_take_which_priority(setting, may, instances, expected):
    sc = scenario(f"deployment.realtime_priority={setting}")
    assert priority.wanted(sc, instances, may=may) == expected


def test_lockstep_keeps_normal_scheduling():
    sc = load_scenario(GIVE_WAY, ["deployment.realtime_priority=35"])
    assert sc.simulation.mode == "lockstep"
    assert priority.wanted(sc, VESSEL, may=True) == 0


@pytest.mark.parametrize("value", ["100", "-1", '"high"', "true", "2.5"])
def test_a_bad_priority_is_named(value):
    with pytest.raises(ScenarioError, match=r"deployment\.realtime_priority: .*SCHED_FIFO priority from 1 to 99"):
        scenario(f"deployment.realtime_priority={value}")


def test_a_priority_the_host_does_not_allow_is_refused_before_the_run(tmp_path, monkeypatch):
    monkeypatch.setattr(priority, "allowed", lambda p: False)
    with pytest.raises(InputError, match=r"deployment\.realtime_priority = 35: this host does not allow"):
        preflight.plan(scenario("deployment.realtime_priority=35"), tmp_path / "out")
    assert not (tmp_path / "out").exists()
    # auto falls back; a lockstep run and a run whose loop is all external do not ask
    preflight.plan(scenario(), tmp_path / "a")
    preflight.plan(load_scenario(GIVE_WAY, ["deployment.realtime_priority=35"]), tmp_path / "b")
    sc = scenario("deployment.realtime_priority=35")
    preflight.plan(sc, tmp_path / "c",
                external=[i for i in kinds.service_instances(sc) if not kinds.kind_of(i).observer])


def _session_under_fifo() -> Any:
    """In a spawned process: SCHED_FIFO at AUTO_PRIORITY, then a Zenoh session with a subscriber (its
    threads started after it). Close it."""
    import zenoh

    from usvcosim.services.runtime.session import configure_runtime

    priority.apply(priority.AUTO_PRIORITY)
    configure_runtime()
    conf = zenoh.Config()
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    s = zenoh.open(conf)
    s.declare_subscriber("x/y", lambda sample: None)
    # a thread is listed as "python" (its creator's name) until it names itself: wait for Zenoh's names
    deadline = time.monotonic() + 5.0
    while not any(n.startswith(("app-", "tx-")) for n in _tasks().values()) and time.monotonic() < deadline:
        time.sleep(0.01)
    return s


def _tasks() -> dict[int, str]:
    return {int(t): Path(f"/proc/self/task/{t}/comm").read_text().strip() for t in os.listdir("/proc/self/task")}


def _threads_after_apply(out: mp.Queue) -> None:  # type: ignore[type-arg]
    with _session_under_fifo():
        out.put({f"{name}/{t}": priority.describe(t) for t, name in _tasks().items()})


@pytest.mark.skipif(not priority.allowed(priority.AUTO_PRIORITY), reason="this host does not allow SCHED_FIFO")
def test_every_thread_of_the_process_runs_under_it_zenohs_too():
    threads = in_spawned(_threads_after_apply, timeout_s=30)
    assert any(n.startswith(("app-", "tx-")) for n in threads), threads  # Zenoh's, started after apply
    assert set(threads.values()) == {f"SCHED_FIFO {priority.AUTO_PRIORITY}"}, threads


def _threads_after_favour(out: mp.Queue) -> None:  # type: ignore[type-arg]
    import sys
    import threading

    unfavoured = priority.favour_receivers()  # normal scheduling: nothing to do
    interval = sys.getswitchinterval()
    with _session_under_fifo():
        favoured = priority.favour_receivers()
        me = threading.get_native_id()
        tasks = _tasks()
        out.put({"unfavoured": (unfavoured, interval), "favoured": (favoured, sys.getswitchinterval()),
                 "main": priority.describe(me), "others": {f"{n}/{t}": priority.describe(t)
                                                           for t, n in tasks.items() if t != me},
                 "process": priority.describe()})


@pytest.mark.skipif(not priority.allowed(priority.AUTO_PRIORITY + 1), reason="this host does not allow SCHED_FIFO")
def test_a_loop_process_puts_zenohs_threads_one_above_its_steps():
    """So that a sample arriving while the steps hold the cores is taken at once: every thread but the
    main one at the loop's priority + 1 and a GIL switch interval of 0.1 ms; a process under normal
    scheduling is left as it is."""
    r = in_spawned(_threads_after_favour, timeout_s=30)
    assert r["unfavoured"] == (0, 0.005)
    assert r["favoured"][0] == priority.AUTO_PRIORITY + 1
    assert r["favoured"][1] == pytest.approx(priority.RECEIVE_SWITCH_S, rel=1e-6)  # Python keeps it in µs
    assert r["main"] == f"SCHED_FIFO {priority.AUTO_PRIORITY}"
    assert any(n.startswith(("app-", "tx-")) for n in r["others"]), r
    assert set(r["others"].values()) == {f"SCHED_FIFO {priority.AUTO_PRIORITY + 1}"}, r
    assert r["process"] == f"SCHED_FIFO {priority.AUTO_PRIORITY}, receivers {priority.AUTO_PRIORITY + 1}"


def test_describe_says_normal_for_this_process():
    assert priority.describe() == "normal"
    priority.apply(0)  # 0: left alone
    assert priority.describe() == "normal"


def test_a_service_whose_host_refuses_says_so(monkeypatch):
    def refuse(n: int) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(priority, "apply", refuse)
    monkeypatch.setattr(priority, "hold_idle_poll", lambda: None)  # not in the test process
    monkeypatch.setattr(priority, "allowed", lambda p: True)
    assert "auto: SCHED_FIFO 20 refused (Operation not permitted); normal scheduling" in \
        priority.take(scenario(), VESSEL)
    with pytest.raises(ValueError, match=r"realtime_priority = 35: this host refused SCHED_FIFO"):
        priority.take(scenario("deployment.realtime_priority=35"), VESSEL)
    assert priority.take(scenario(), ["recorder"]) is None  # nothing asked, nothing refused


# --- deployment.idle_poll --------------------------------------------------------------------------

@pytest.mark.parametrize("sets, instances, expected", [
    ([], VESSEL, True),
    ([], ["traffic"], True),
    (['deployment.idle_poll="on"'], VESSEL, True),
    (['deployment.idle_poll="off"'], VESSEL, False),
    ([], ["recorder"], False),  # an observer never asks
])
def test_which_processes_ask_for_idle_polling(sets, instances, expected):
    assert priority.polls(scenario(*sets), instances) is expected
    assert priority.polls(load_scenario(GIVE_WAY, sets), instances) is False  # lockstep never


def _read_cpu_latency() -> int:
    fd = os.open(priority.CPU_LATENCY, os.O_RDONLY)
    try:
        return int.from_bytes(os.read(fd, 4), "little")
    finally:
        os.close(fd)


def _held_while_serving(out: mp.Queue) -> None:  # type: ignore[type-arg]
    warning = priority.take(scenario("deployment.realtime_priority=0"), VESSEL)
    out.put((warning, _read_cpu_latency(), priority.describe()))


@pytest.mark.skipif(not os.access(priority.CPU_LATENCY, os.W_OK), reason="this host does not allow PM QoS requests")
def test_a_realtime_loop_process_holds_zero_wakeup_latency_while_it_lives():
    """The kernel's own aggregate (reading /dev/cpu_dma_latency) is 0 while the service process holds its
    request, and what it was once the process has gone; the service says so in its scheduling."""
    before = _read_cpu_latency()
    warning, during, said = in_spawned(_held_while_serving, timeout_s=30)
    assert warning is None and during == 0 and said == "normal, idle polling"
    assert _read_cpu_latency() == before


def test_idle_polling_asked_for_where_it_cannot_be_had_is_refused_before_the_run(tmp_path, monkeypatch):
    monkeypatch.setattr(priority, "CPU_LATENCY", tmp_path / "no-such-device")
    with pytest.raises(InputError, match=r'deployment\.idle_poll = "on": this host does not let'):
        preflight.plan(scenario('deployment.idle_poll="on"'), tmp_path / "out")
    assert not (tmp_path / "out").exists()
    preflight.plan(scenario(), tmp_path / "a")  # auto: goes without
    assert priority.take(scenario("deployment.realtime_priority=0"), VESSEL) is None  # nothing held, no warning
    assert not priority._held_latency


def test_a_bad_idle_poll_is_named():
    with pytest.raises(ScenarioError, match=r"deployment\.idle_poll"):
        scenario('deployment.idle_poll="always"')
