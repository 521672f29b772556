"""A run on hosts of its own (`usvcosim run --netns`, deployment.hosts = "netns"): each host a network namespace
(services.runtime.netns), each with a Zenoh router of its own, as a deployment over a radio would be.

* `run_on_hosts` (the command, outside): makes the hosts, starts the runner inside the shore's namespace with
  the same scenario, run id and folder, forwards Ctrl-C and SIGTERM to it, and removes the hosts and every
  process in them when it ends, however it ends.
* `hosts_bus` (the runner, inside the shore): the routers - the shore's, which the runner and the shore's
  services join, and one per vessel linked to it, which that vessel's services join - each with the run's
  authentication (every router has its own dictionary of those who join it) and access control (a vessel's
  router may put on the shore's router what its vessel's services may; it trusts what comes over its link
  from the shore, checked there); every service a client of its host's router, started in its host's
  namespace with the command a user would type there (`usvcosim service ...`).
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from usvcosim.contracts.errors import InputError
from usvcosim.contracts.scenario_file import standalone_document
from usvcosim.services import kinds
from usvcosim.services.runtime import launcher, netns, priority
from usvcosim.services.runtime.containers import ENVIRONMENT, host_of
from usvcosim.services.runtime.netns import SHORE, Topology
from usvcosim.services.runtime.preflight import Plan
from usvcosim.services.runtime.security import RUNNER_USER, BusSecurity, access_control, user_of
from usvcosim.services.runtime.session import configure_runtime, peer_config, reachable, runner_session
from usvcosim.services.runtime.supervisor import RunFailed

ROUTER_PORT = 7447
ROUTER_START_S = 10.0


def lan_endpoint(t: Topology, host: str) -> str:
    return f"tcp/{t.hosts[host].address}:{ROUTER_PORT}"


def local_endpoint(t: Topology, host: str) -> str:
    """Where a host's own processes join its router: the shore's on its LAN address (the runner is there),
    a vessel's on its loopback."""
    return lan_endpoint(t, host) if host == SHORE else f"tcp/127.0.0.1:{ROUTER_PORT}"


@dataclass
class RouterProcess:
    host: str
    proc: subprocess.Popen
    log_path: Path


@dataclass
class HostsBus:
    """The bus of a run on hosts (the runner's view, like runner.HostedBus): its session on the shore's
    router, the routers it started, the service processes, the private folder."""

    topology: Topology
    endpoint: str
    security: BusSecurity
    private: Path
    session: Any = None
    procs: list[launcher.ServiceProcess] = field(default_factory=list)
    routers: dict[str, RouterProcess] = field(default_factory=dict)

    def buses(self, group: tuple[str, ...], started: Sequence[tuple[str, ...]]) -> list[launcher.Bus]:
        """Each service a client of its host's router (no peer links across hosts)."""
        endpoint = local_endpoint(self.topology, host_of(group[0]))
        return [launcher.Bus(endpoint, self.security.service_file(i)) for i in group]

    def prefix(self, group: tuple[str, ...]) -> list[str]:
        return self.topology.prefix(host_of(group[0]))

    def environment(self, group: tuple[str, ...]) -> dict[str, str]:
        """What a compose container of these services has (services.runtime.containers: one definition)."""
        return dict(ENVIRONMENT)

    def info(self) -> dict[str, Any]:
        """For run.json: the hosts, their namespaces and addresses, the routers' endpoints and pids."""
        t = self.topology
        return {"lan": t.lan, "hosts": {n: {"namespace": h.namespace, "address": h.address, "port": h.port,
                                            "router": lan_endpoint(t, n),
                                            "router_pid": self.routers[n].proc.pid if n in self.routers else None}
                                        for n, h in t.hosts.items()}}


    def explain(self, failure: RunFailed) -> RunFailed:
        """A failure said of the host behind it, when there is one: a host's router that exited (its computer
        lost power), or a vessel's host that cannot be reached (its link is down: the radio out of range). Its
        services go silent with it - and so, as they wait for its messages, do those on the shore, whichever
        of them the barrier names first. The hosts are asked over the LAN (a TCP connection to each router),
        from the shore."""
        t = self.topology
        # a router that is killed closes its links before it can be reaped: the run may hear of the loss first
        deadline = time.monotonic() + (ROUTER_EXIT_S if failure.service == "router" else 0.0)
        while True:
            for host, r in self.routers.items():
                if (code := r.proc.poll()) is not None:
                    return RunFailed(f"router@{host}", f"the router of host {host} exited with code {code} "
                                     f"({r.log_path}); {failure.service}: {failure.reason}")
            if time.monotonic() >= deadline:
                break
            time.sleep(0.05)
        down = [h for h in t.hosts if h != SHORE and reachable(lan_endpoint(t, h), UNREACHABLE_S) is not None]
        if not down:
            return failure
        behind = [i for p in self.procs for i in p.instances if host_of(i) in down]
        return RunFailed(f"host {', '.join(down)}", f"unreachable over the LAN (its router at "
                         f"{', '.join(lan_endpoint(t, h) for h in down)} does not answer): its services "
                         f"{', '.join(behind)} are cut off; {failure.service}: {failure.reason}")


#: How long a host's router is given to answer a TCP connection before the host is said unreachable.
UNREACHABLE_S = 1.0
#: How long a router the run lost is given to be seen exited (a killed process closes its sockets first).
ROUTER_EXIT_S = 2.0


def router_files(p: Plan, instances: list[str], security: BusSecurity, private: Path) -> dict[str, Path]:
    """Each host's router configuration (`usvcosim router --config`): where it listens, the shore's router it
    links to, its credentials and the dictionary of those who join it, its access control."""
    t = p.topology
    assert t is not None
    owned = kinds.owned_keys(p.prep.scenario, p.run_id)
    on: dict[str, list[str]] = {h: [] for h in t.hosts}
    for i in instances:
        on[host_of(i) if i not in p.external else SHORE].append(i)
    folder = private / "routers"
    folder.mkdir()
    # a link between hosts may be silent for longer than a lockstep step may: the barrier names a host gone
    patience = p.prep.scenario.simulation.barrier_timeout_s + 5.0
    # realtime: every message between hosts passes the routers, which run a step above the loop's processes
    # (as the services' own Zenoh threads do: priority.favour_receivers), or they wait for the steps to end
    loop = [i for i in instances if not kinds.kind_of(i).observer]
    prio = priority.wanted(p.prep.scenario, loop)
    router_prio = min(99, prio + 1) if prio else 0
    files = {}
    for host in t.hosts:
        me = f"router@{host}"
        mine = {i: owned.get(i, []) for i in on[host]}
        if host == SHORE:
            joiners = [RUNNER_USER, *on[host], *(f"router@{v}" for v in t.hosts if v != SHORE)]
            acl = access_control(p.run_id, mine, {user_of(f"router@{v}"): {i: owned.get(i, []) for i in on[v]}
                                                  for v in t.hosts if v != SHORE}, trusted_users=[RUNNER_USER])
            listen, connect = [lan_endpoint(t, host)], []
        else:
            joiners = on[host]
            acl = access_control(p.run_id, mine, trusted_interfaces=[t.hosts[host].veth])
            listen, connect = [local_endpoint(t, host), lan_endpoint(t, host)], [lan_endpoint(t, SHORE)]
        c = security.credentials[me]
        files[host] = folder / f"{host}.json"
        files[host].write_text(json.dumps({
            "listen": listen, "connect": connect, "access_control": acl, "patience_s": patience,
            "priority": router_prio,
            "auth": {"user": c.user, "password": c.password,
                     "dictionary_file": str(security.dictionary(f"{host}.dict", joiners))}}, indent=2))
    return files


def start_router(t: Topology, host: str, config: Path, out: Path) -> RouterProcess:
    log = out / "logs" / f"router.{host}.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "wb") as fh:
        proc = subprocess.Popen([*t.prefix(host), sys.executable, "-m", "usvcosim", "router", f"--config={config}"],
                                stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
    return RouterProcess(host, proc, log)


def stop_routers(routers: Sequence[RouterProcess]) -> None:
    for r in routers:
        if r.proc.poll() is None:
            r.proc.terminate()
    for r in routers:
        try:
            r.proc.wait(timeout=3.0)
        except subprocess.TimeoutExpired:
            r.proc.kill()
            r.proc.wait(timeout=3.0)


@contextmanager
def hosts_bus(p: Plan, instances: list[str]) -> Iterator[HostsBus]:
    """The routers of every host, the runner's session on the shore's; at the end every service process and
    router it started is stopped, the session closed and the private folder removed."""
    t = p.topology
    assert t is not None
    configure_runtime()
    private = Path(tempfile.mkdtemp(prefix=f"usvcosim-{p.run_id}-"))
    try:
        security = BusSecurity.create(private / "secrets", [*instances, *(f"router@{h}" for h in t.hosts)],
                                      p.external)
        endpoint = lan_endpoint(t, SHORE)
        for i in p.external:
            security.external_file(p.out, i, endpoint)
        bus = HostsBus(t, endpoint, security, private)
        try:
            for host, config in router_files(p, instances, security, private).items():
                bus.routers[host] = start_router(t, host, config, p.out)
            deadline = time.monotonic() + ROUTER_START_S
            for host, r in bus.routers.items():
                while (why := reachable(lan_endpoint(t, host), 0.5)) is not None:
                    if r.proc.poll() is not None or time.monotonic() > deadline:
                        raise InputError(f"the router of host {host} did not start ({why}): {r.log_path}")
                    time.sleep(0.05)
            with runner_session(peer_config(endpoint, security.service_file(RUNNER_USER)), p.run_id) as session:
                bus.session = session
                yield bus
        finally:
            launcher.stop_all(bus.procs, grace_s=0.0, term_s=3.0)
            stop_routers(list(bus.routers.values()))
    finally:
        shutil.rmtree(private, ignore_errors=True)


def wait_through_ctrl_c(proc: subprocess.Popen) -> int:
    """Its exit code. A Ctrl-C meanwhile reached it too (or was forwarded to it): it is stopping, so wait on."""
    while True:
        try:
            return proc.wait()
        except KeyboardInterrupt:
            continue


def run_on_hosts(p: Plan, args: Sequence[str]) -> int:
    """The command outside: the hosts made, the runner started in the shore's namespace (with `args`: the
    command line's options it needs again), its Ctrl-C and SIGTERM forwarded, its exit code returned; the
    hosts and every process in them removed whatever happens."""
    scenario = p.prep.scenario
    t = Topology.plan(p.run_id, [v.name for v in scenario.vessels], scenario.deployment.uplink_kbps)
    private = Path(tempfile.mkdtemp(prefix=f"usvcosim-{p.run_id}-hosts-"))
    forwarded: list[int] = []
    proc: subprocess.Popen | None = None

    def forward(signum: int, frame: Any) -> None:
        if proc is not None and proc.poll() is None and signum not in forwarded:
            forwarded.append(signum)
            proc.send_signal(signum)

    previous = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        doc = private / "scenario.json"
        doc.write_text(json.dumps(standalone_document(scenario)))
        topology = t.save(private / "topology.json")
        netns.create(t)
        cmd = [*t.prefix(SHORE), sys.executable, "-m", "usvcosim", "run", str(doc), f"--out={p.out}",
               f"--run-id={p.run_id}", f"--netns-inside={topology}", *args,
               *(f"--external={i}" for i in p.external), *(["--overwrite"] if p.overwrite else [])]
        proc = subprocess.Popen(cmd, start_new_session=True)  # only what we forward reaches it
        return wait_through_ctrl_c(proc)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
        netns.destroy(t)
        shutil.rmtree(private, ignore_errors=True)


def run_guest(out: Path, command: Sequence[str]) -> int:
    """`usvcosim netns-host OUT -- COMMAND`: COMMAND on a host of its own joined to the LAN of the `--netns`
    run writing to OUT (a HIL participant, an outside COLAV, a tool), as a computer of its own plugged into
    the shore's network; the host removed when COMMAND ends (or with the run's hosts). Its exit code."""
    netns.check()
    try:
        doc = json.loads((out / "run.json").read_text())
    except (OSError, json.JSONDecodeError):
        raise InputError(f"{out}: no run.json (give the output folder of a running --netns run)") from None
    if "hosts" not in doc or doc.get("finished"):
        raise InputError(f"{out}: not a running --netns run ({'it has ended' if doc.get('finished') else 'no hosts'})")
    t = Topology.plan(doc["run_id"], [h for h in doc["hosts"] if h != SHORE])
    if t.lan not in netns.existing():
        raise InputError(f"{out}: run {doc['run_id']}'s LAN ({t.lan}) is gone")
    if not command:
        raise InputError("netns-host: give the command to run, after --")
    guest = netns.add_guest(t)
    print(f"usvcosim: host {guest.namespace} at {guest.address} on run {doc['run_id']}'s LAN (the shore's router: "
          f"{doc['hosts'][SHORE]['router']})", file=sys.stderr)
    try:
        proc = subprocess.Popen([*netns.Topology.prefix_of(guest.namespace), *command])
        return wait_through_ctrl_c(proc)
    finally:
        netns.remove_guest(guest)
