"""A run on hosts of their own (`usvcosim run --netns`): the shore and each vessel a Linux network namespace
with its own Zenoh router, joined by a bridge. What it must do is what one host does - byte for byte in
lockstep - and what a radio does to it must be ridden out or said: a link cut for a few seconds recovers
with the same numbers; a link cut for good, or a router gone, stops the run naming the host within its
barrier timeout, the files whole; and however it ends, no namespace and no process is left behind.

Needs root (network namespaces): skipped, saying so, where the machine does not allow them."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from compose_file import container_command, container_environment, load_compose
from netns_faults import cut, cut_for, during, kill_router, no_namespaces, start, topology_of

from usvcosim.services.results.timeseries import read_timeseries
from usvcosim.services.runtime import netns
from usvcosim.services.runtime.hosts import local_endpoint

ROOT = Path(__file__).resolve().parents[2]
#: The built-in default scenario (two vessels in formation, traffic, COLAV on each vessel), 120 s of it.
SHORT = ("--set", "simulation.duration_s=120")
BARRIER_S = 10.0  # the default scenario's simulation.barrier_timeout_s


pytestmark = pytest.mark.skipif((why := no_namespaces()) is not None, reason=f"no network namespaces: {why}")


def ours() -> list[str]:
    """The run's namespaces still on the machine (every run's stem is usv + 6 hex digits)."""
    return [ns for ns in netns.existing() if ns.startswith("usv") and not ns.startswith("usvprobe")]


def processes_of(out: Path) -> list[int]:
    """Processes whose command line names the run's output folder (its runner, services, routers)."""
    pids = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit() and int(proc.name) != os.getpid():
            try:
                if str(out).encode() in (proc / "cmdline").read_bytes():
                    pids.append(int(proc.name))
            except OSError:
                pass
    return pids


def started_as(t: netns.Topology) -> dict[tuple[str, ...], tuple[str, list[str], dict[str, str]]]:
    """Every service process of the run, by the services it serves: its host, its `usvcosim` arguments and
    its environment, read from /proc in each host's namespace."""
    found = {}
    for host, h in t.hosts.items():
        for pid in netns.pids(h.namespace):
            try:
                argv = Path(f"/proc/{pid}/cmdline").read_bytes().decode().split("\0")[:-1]
                environ = dict(e.split("=", 1) for e in Path(f"/proc/{pid}/environ").read_bytes().decode()
                               .split("\0") if "=" in e)
            except OSError:
                continue
            if argv[1:4] == ["-m", "usvcosim", "service"]:
                found[served(argv[3:])] = (host, argv[3:], environ)
    return found


def served(args: list[str]) -> tuple[str, ...]:
    """The services a `usvcosim service ...` command line serves."""
    return tuple(a for a in args[1:] if not a.startswith("--"))


def argv_of(pid: int) -> list[bytes]:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:  # it ended meanwhile
        return []


def left_behind(out: Path, before: list[str]) -> list[str]:
    return [ns for ns in ours() if ns not in before] + [f"pid {p}" for p in processes_of(out)]


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> bytes:
    out = tmp_path_factory.mktemp("inprocess")
    proc = subprocess.run([sys.executable, "-m", "usvcosim", "run", "--in-process", "--no-plots", "--quiet",
                           "--out", str(out), *SHORT], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    return (out / "timeseries.csv").read_bytes()


#: odin's link limited well below what it carries unlimited (~2.3 KB a step from odin at ~150 steps/s,
#: ~3 Mbit/s): lockstep slows to what the link takes
UPLINK_KBPS = 1200


def test_a_run_on_hosts_equals_the_run_on_one_host_byte_for_byte(tmp_path, reference):
    """Each vessel's services in its own namespace, behind its router, odin's link limited below what the
    run would send over it: the lockstep run's numbers are those of the in-process run."""
    before = ours()
    out = tmp_path / "run"
    seen: dict[str, str] = {}

    def look(t: netns.Topology) -> None:
        doc = json.loads((out / "run.json").read_text())
        pid = doc["hosts"]["odin"]["router_pid"]
        seen["router_ns"] = subprocess.run(["ip", "netns", "identify", str(pid)], capture_output=True,
                                           text=True).stdout.strip()
        seen["odin_ns"] = t.hosts["odin"].namespace
        seen["started"] = started_as(t)
        seen["endpoints"] = {h: local_endpoint(t, h) for h in t.hosts}
        seen["run_id"], seen["scenario"] = doc["run_id"], doc["scenario"]
        time.sleep(2.0)
        seen["qdisc"] = subprocess.run(["ip", "netns", "exec", t.hosts["odin"].namespace, "tc", "-s", "qdisc",
                                        "show", "dev", t.hosts["odin"].veth], capture_output=True, text=True).stdout

    proc, _ = during(out, look, *SHORT, "--set", f"deployment.uplink_kbps={{odin={UPLINK_KBPS}}}")
    assert proc.returncode == 0, proc.stderr
    assert seen["router_ns"] == seen["odin_ns"], seen  # odin's router runs on odin's host
    # each host's processes started as the compose file's containers are (one definition both use): the
    # same command, with the run's values for what the compose site chooses, and the same environment
    services = load_compose()["services"]
    containers = {served(c["command"]): c for n, c in services.items() if n not in ("zenoh", "runner")}
    assert sorted(seen["started"]) == sorted(containers)
    for name, svc in containers.items():
        host, argv, environ = seen["started"][name]
        env = {"ZENOH_ENDPOINT": seen["endpoints"][host], "RUN_ID": seen["run_id"], "SCENARIO": seen["scenario"]}
        expected = container_command(svc, env, str(out))
        assert argv[:len(expected)] == expected, (name, argv)
        assert container_environment(svc, env).items() <= environ.items(), (name, environ)
    # the token bucket is on odin's link, and it held packets back: the limit was binding
    assert "tbf" in seen["qdisc"] and f"{UPLINK_KBPS}Kbit" in seen["qdisc"], seen["qdisc"]
    overlimits = re.search(r"overlimits (\d+)", seen["qdisc"])
    assert overlimits is not None and int(overlimits.group(1)) > 0, seen["qdisc"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] is True, summary["failure"]
    assert (out / "timeseries.csv").read_bytes() == reference
    assert {"shore", "odin", "frigg"} <= set(json.loads((out / "run.json").read_text())["hosts"])
    assert not left_behind(out, before)


def test_a_link_cut_for_a_few_seconds_is_ridden_out_with_the_same_numbers(tmp_path, reference):
    """The radio of odin out of range for 5 s (half the barrier timeout), then back: TCP retransmits what
    was lost and lockstep goes on; nothing is lost or changed."""
    before = ours()
    out = tmp_path / "run"
    proc, _ = during(out, cut_for("odin", BARRIER_S / 2), *SHORT)
    assert proc.returncode == 0, proc.stderr
    assert (out / "timeseries.csv").read_bytes() == reference
    assert not left_behind(out, before)


def test_a_link_cut_for_good_stops_the_run_naming_the_host_within_the_barrier(tmp_path):
    before = ours()
    out = tmp_path / "run"
    cut_at: list[int] = []

    def act(t: netns.Topology) -> None:
        cut_at.append(time.time_ns())
        cut("odin")(t)

    barrier_s = 5.0  # shorter than the default's 10 s: the test waits it out
    proc, _ = during(out, act, *SHORT, "--set", f"simulation.barrier_timeout_s={barrier_s}")
    assert proc.returncode == 1, proc.stderr
    assert "host odin failed: unreachable over the LAN" in proc.stderr, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    failure = summary["failure"]
    assert summary["completed"] is False and failure["service"] == "host odin", failure
    assert "plant@odin" in failure["reason"] and "controller@odin" in failure["reason"], failure
    # said once the barrier timeout is over, and not much later (a second to ask the hosts, a step's time)
    named_s = (failure["detected_at_ns"] - cut_at[0]) / 1e9
    assert named_s < barrier_s + 3.0, named_s
    # the files are whole: the timeseries parses, row after row, up to where the run stopped
    rows = read_timeseries(out / "timeseries.csv")
    assert 0 < len(rows["t_s"]) < 1200 and rows["t_s"][-1] == pytest.approx((len(rows["t_s"]) - 1) * 0.1)
    assert not left_behind(out, before)


@pytest.mark.parametrize("host", ["shore", "odin"])
def test_a_router_gone_stops_the_run_naming_it(tmp_path, host):
    before = ours()
    out = tmp_path / "run"
    proc, after_s = during(out, kill_router(out, host), *SHORT)
    assert proc.returncode == 1, proc.stderr
    assert f"router@{host} failed: the router of host {host} exited" in proc.stderr, proc.stderr
    assert after_s < BARRIER_S + 10.0, after_s  # noticed by its links closing, long before a barrier would
    assert not left_behind(out, before)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_stopping_the_command_removes_every_host_and_process(tmp_path, sig):
    before = ours()
    out = tmp_path / "run"
    proc = start(out, *SHORT)
    try:
        topology_of(out)
        assert len(ours()) == len(before) + 4  # the LAN, the shore, odin and frigg
        proc.send_signal(sig)
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode not in (0, None), stderr
    assert "Traceback" not in stderr, stderr
    assert json.loads((out / "summary.json").read_text())["completed"] is False
    assert not left_behind(out, before)


def test_a_mistake_in_the_scenario_is_refused_before_any_host_is_made(tmp_path):
    before = ours()
    proc = subprocess.run([sys.executable, "-m", "usvcosim", "run", "--netns", "--out", str(tmp_path / "o"),
                           "--set", "deployment.uplink_kbps={sonar=100}"], capture_output=True, text=True,
                          timeout=60, cwd=ROOT)
    assert proc.returncode == 2 and "deployment.uplink_kbps: sonar: not a host of the run" in proc.stderr, proc.stderr
    assert ours() == before and not (tmp_path / "o").exists()


#: The thesis's give-way crossing in realtime at 50 Hz, a vessel's controller and COLAV each on its own host:
#: the radio link (the other vessel's state) crosses the LAN and three routers, with 50 ms emulated delay.
GIVE_WAY = str(ROOT / "scenarios" / "thesis" / "give-way.toml")
REALTIME = ("--mode", "realtime", "--set", "simulation.step_s=0.02", "--set", "simulation.duration_s=8",
            "--set", 'formation.placement="per-vessel"', "--set", 'colav.placement="per-vessel"',
            "--set", "links.radio.delay_s=0.05")
#: What odin sends over its link in that run, measured (veth counters): ~1.3 Mbit/s. Half of it binds.
BINDING_KBPS = 600


def recorded(out: Path, prefix: str) -> dict[str, list[dict]]:
    from usvcosim.services.results.recording import read_messages

    found: dict[str, list[dict]] = {}
    for channel, message in read_messages(out / "recording.mcap"):
        if channel.topic.startswith(prefix):
            found.setdefault(channel.topic, []).append(json.loads(message.data))
    return found


def said_as_received(out: Path, summary: dict) -> None:
    """What summary.json says of the links, the deadline misses and the clocks is what the receivers logged,
    delivery by delivery, in the recording (`/latency`, `/deadline_miss`, `/clock`: each receiver's telemetry,
    a path of its own beside its final report)."""
    from usvcosim.services.algorithms.stats import percentile
    from usvcosim.services.results.recording import read_timing

    rows = [r for topic, rs in recorded(out, "/latency/").items() if topic.endswith("/radio") for r in rs]
    radio = summary["links"]["radio"]
    # every message over the link was delivered to a step or lost (none is lost here: no emulated loss);
    # one still inside its emulated delay when its receiver's last step ran is no message of the run's, and
    # the initial states (stamp 0, known to all at t = 0) were delivered at step 0 without crossing it
    sent = [r for r in rows if r["stamp"] > 0]
    assert radio["dropped"] == 0 and len(sent) == radio["messages"], (len(sent), radio)
    transport = [r["transport_ms"] for r in rows if r["transport_ms"] is not None]
    for field, values, q in (("latency_p50_ms", [r["latency_ms"] for r in rows], 50),
                             ("latency_p99_ms", [r["latency_ms"] for r in rows], 99),
                             ("transport_p50_ms", transport, 50), ("transport_p99_ms", transport, 99)):
        assert percentile(values, q) == pytest.approx(radio[field], abs=1e-3), field  # the same samples
    assert max(r["latency_ms"] for r in rows) == pytest.approx(radio["latency_max_ms"], abs=1e-3)
    misses = read_timing(out / "recording.mcap").misses
    assert sum(len(late) for _, late in misses) == summary["timing"]["deadline_misses"]
    # one kernel under every namespace: the true offset is 0, so each estimate lies within +- rtt / 2
    clocks = [r for rs in recorded(out, "/clock/").values() for r in rs]
    assert clocks and all(abs(r["offset_ms"]) <= r["rtt_ms"] / 2 + 1e-3 for r in clocks)
    assert {r["service"] for r in clocks} == set(summary["services"])  # every host's services were probed


def test_realtime_across_hosts_says_what_its_receivers_saw(tmp_path):
    """50 Hz in realtime across the namespaces, no limit: it keeps pace, the radio's latency is the delay on top
    of the transport across the LAN, and the summary's figures are the receivers' own."""
    before = ours()
    out = tmp_path / "run"
    proc = start(out, GIVE_WAY, *REALTIME)
    try:
        topology_of(out, rows=50)
        doc = json.loads((out / "run.json").read_text())
        routers = {h: os.sched_getparam(v["router_pid"]).sched_priority for h, v in doc["hosts"].items()}
        services = {os.sched_getparam(p).sched_priority for p in processes_of(out) if argv_of(p)[3:4] == [b"service"]}
        _, stderr = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, stderr
    # every message between hosts passes the routers: they run a step above the loop's processes (as their
    # own Zenoh threads do), or a message waits for the steps that hold both cores (its p50 was 2x)
    loop = max(services)
    assert loop > 0 and set(routers.values()) == {loop + 1}, (routers, services)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] and summary["steps"] == 400
    assert all(s["state"] == "stopped" for s in summary["services"].values()), summary["services"]
    radio = summary["links"]["radio"]
    assert abs(radio["latency_p50_ms"] - 50.0 - radio["transport_p50_ms"]) < 1.0, radio
    said_as_received(out, summary)
    assert not left_behind(out, before)


def test_realtime_over_a_link_slower_than_its_traffic_never_says_more_than_it_knows(tmp_path):
    """odin's link limited to half of what it sends: realtime cannot keep up, and its messages queue behind
    the limit. The run says so - the deadline misses and the latencies its receivers saw - or, where odin's
    services could not report how they ended (their router wedges under the backlog: zenoh#1876), fails
    naming them. It never says `completed` with a member's report missing."""
    before = ours()
    out = tmp_path / "run"
    proc = start(out, GIVE_WAY, *REALTIME, "--set", f"deployment.uplink_kbps={{odin={BINDING_KBPS}}}")
    _, stderr = proc.communicate(timeout=240)
    summary = json.loads((out / "summary.json").read_text())
    assert "Traceback" not in stderr, stderr
    if proc.returncode == 0:
        assert summary["completed"] and all(s["state"] == "stopped" for s in summary["services"].values())
        assert summary["timing"]["deadline_misses"] > 0  # it could not keep up, and says so
        # what crossed odin's link waited in the queue: far above the LAN's own few ms
        assert summary["links"]["radio"]["transport_p99_ms"] > 100.0, summary["links"]
        said_as_received(out, summary)
    else:
        assert proc.returncode == 1 and summary["completed"] is False, stderr
        failure = summary["failure"]
        assert failure["service"].endswith("@odin") or failure["service"] == "host odin", failure
        assert f"{failure['service']} failed" in stderr, stderr
        rows = read_timeseries(out / "timeseries.csv")  # the recorder's files are whole
        assert len(rows["t_s"]) == summary["steps"]
    assert not left_behind(out, before)


def test_a_participant_on_a_host_of_its_own_joins_the_shore_s_router_with_its_credentials(tmp_path, reference):
    """HIL across hosts: odin's controller left to an outside participant (`--external`), started on a host of
    its own on the run's LAN (`usvcosim netns-host`) with the credentials the run wrote for it. It joins the
    shore's router across the LAN, and the lockstep run's numbers are those of the in-process run."""
    before = ours()
    out = tmp_path / "run"
    proc = start(out, *SHORT, "--external", "controller@odin")
    guest: subprocess.Popen | None = None
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                doc = json.loads((out / "run.json").read_text())
                cred = Path(doc["credentials"]["controller@odin"])
                if "hosts" in doc and cred.exists():
                    break
            except (OSError, json.JSONDecodeError, KeyError):
                pass
            time.sleep(0.1)
        else:
            raise AssertionError("the run did not write its run.json and credentials")
        endpoint = json.loads(cred.read_text())["endpoint"]
        assert endpoint == doc["hosts"]["shore"]["router"]  # the shore's router, on its LAN address
        guest = subprocess.Popen([sys.executable, "-m", "usvcosim", "netns-host", str(out), "--", sys.executable, "-m",
                                  "usvcosim", "service", "controller@odin", f"--connect={endpoint}",
                                  f"--run={doc['run_id']}", f"--scenario={doc['scenario']}", f"--out={out}",
                                  f"--credentials={cred}"], stderr=subprocess.PIPE, text=True, cwd=ROOT)
        assert guest.stderr is not None
        said = guest.stderr.readline()
        assert re.match(r"usvcosim: host usv[0-9a-f]{6}-g0 at 10\.77\.0\.100 on run ", said), said
        where = ""
        for _ in range(100):  # the participant runs inside the guest's namespace: neither the shore's nor odin's
            pids = [p for p in processes_of(out) if argv_of(p)[3:5] == [b"service", b"controller@odin"]]
            if pids:
                where = subprocess.run(["ip", "netns", "identify", str(pids[0])], capture_output=True,
                                       text=True).stdout.strip()
                break
            time.sleep(0.1)
        assert where.endswith("-g0"), where
        _, stderr = proc.communicate(timeout=180)
        assert guest.wait(timeout=60) == 0, guest.stderr.read()
    finally:
        for p in (proc, guest):
            if p is not None and p.poll() is None:
                p.kill()
                p.communicate()
    assert proc.returncode == 0, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] and summary["services"]["controller@odin"]["external"] is True
    assert (out / "timeseries.csv").read_bytes() == reference
    assert not left_behind(out, before)


def test_netns_host_refuses_a_folder_that_is_not_a_running_netns_run(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "usvcosim", "netns-host", str(tmp_path), "--", "true"],
                          capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert proc.returncode == 2 and "no run.json" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
