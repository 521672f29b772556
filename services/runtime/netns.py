"""Hosts of their own for a run on one machine: Linux network namespaces, each a real TCP/IP stack.

`--netns` (deployment.hosts = "netns") puts the run's processes on hosts: the shore (the runner, its router,
the recorder, traffic, a central COLAV) and one per vessel (its router, plant, controller and COLAV). Each
host is a network namespace joined by a veth pair to a bridge in a namespace of its own (the LAN, or the
radio), with addresses only inside the namespaces the run creates (10.77.0.0/24, no route out of them), and
removed at the end with every process in them - on success, failure, Ctrl-C and SIGTERM alike. A host's
`uplink_kbps` becomes a `tc tbf` limit on its veth, both ways. Delay and loss stay emulated by the
middleware (`[links]`): this kernel has no netem.

Needs root (CAP_NET_ADMIN) and iproute2; `check` says what is missing before anything starts.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from usvcosim.contracts.errors import InputError

SUBNET = "10.77.0"
SHORE = "shore"


@dataclass(frozen=True)
class Host:
    name: str  # shore, or a vessel's name
    namespace: str
    address: str  # its LAN address
    veth: str  # its end of the pair (inside the host)
    port: str  # the bridge's end (inside the LAN namespace)


@dataclass
class Topology:
    """The hosts of one run: their namespaces, addresses and the LAN joining them."""

    run_id: str
    lan: str
    hosts: dict[str, Host]
    uplink_kbps: dict[str, float] = field(default_factory=dict)

    @classmethod
    def plan(cls, run_id: str, vessels: list[str], uplink_kbps: dict[str, float] | None = None) -> Topology:
        tag = "usv" + hashlib.sha256(run_id.encode()).hexdigest()[:6]  # a short stem: interface names <= 15
        names = [SHORE, *vessels]
        hosts = {n: Host(n, f"{tag}-{i}", f"{SUBNET}.{i + 1}", f"{tag}h{i}", f"{tag}b{i}")
                 for i, n in enumerate(names)}
        return cls(run_id, f"{tag}-lan", hosts, dict(uplink_kbps or {}))

    @property
    def tag(self) -> str:
        """The stem every name of the run's hosts starts with."""
        return self.lan.removesuffix("-lan")

    def namespaces(self) -> list[str]:
        return [self.lan, *(h.namespace for h in self.hosts.values())]

    def prefix(self, host: str) -> list[str]:
        """The command prefix that runs a command on `host`."""
        return self.prefix_of(self.hosts[host].namespace)

    @staticmethod
    def prefix_of(namespace: str) -> list[str]:
        return ["ip", "netns", "exec", namespace]

    def save(self, path: Path) -> Path:
        path.write_text(json.dumps({"run_id": self.run_id, "lan": self.lan, "uplink_kbps": self.uplink_kbps,
                                    "hosts": {n: asdict(h) for n, h in self.hosts.items()}}, indent=2))
        return path

    @classmethod
    def load(cls, path: Path) -> Topology:
        doc = json.loads(path.read_text())
        return cls(doc["run_id"], doc["lan"], {n: Host(**h) for n, h in doc["hosts"].items()}, doc["uplink_kbps"])


def _ip(*args: str) -> None:
    proc = subprocess.run(["ip", *args], capture_output=True, text=True)
    if proc.returncode != 0:
        raise OSError(f"ip {' '.join(args)}: {proc.stderr.strip() or proc.returncode}")


def check() -> None:
    """Whether this process can make network namespaces: InputError saying what is missing."""
    if shutil.which("ip") is None or shutil.which("tc") is None:
        raise InputError("--netns needs iproute2 (ip and tc) on the PATH")
    if os.geteuid() != 0:
        raise InputError("--netns needs root (CAP_NET_ADMIN) to make network namespaces: run it as root, or "
                         "without --netns")
    probe = f"usvprobe{os.getpid()}"
    try:
        _ip("netns", "add", probe)
    except OSError as exc:
        raise InputError(f"--netns: cannot make a network namespace here ({exc})") from None
    _ip("netns", "del", probe)


def create(t: Topology) -> None:
    """The namespaces, the bridge, the veth pairs, the addresses and the rate limits. On any failure what was
    made is removed again."""
    try:
        _ip("netns", "add", t.lan)
        _ip("-n", t.lan, "link", "add", "br0", "type", "bridge")
        _ip("-n", t.lan, "link", "set", "br0", "up")
        for h in t.hosts.values():
            _attach(t, h)
            kbps = t.uplink_kbps.get(h.name)
            if kbps:
                limit(t, h.name, kbps)
    except Exception:
        destroy(t)
        raise


def _attach(t: Topology, h: Host) -> None:
    """A host's namespace, joined to the LAN's bridge by a veth pair, at its address."""
    _ip("netns", "add", h.namespace)
    _ip("-n", h.namespace, "link", "set", "lo", "up")
    _ip("link", "add", h.veth, "type", "veth", "peer", "name", h.port)
    _ip("link", "set", h.veth, "netns", h.namespace)
    _ip("link", "set", h.port, "netns", t.lan)
    _ip("-n", t.lan, "link", "set", h.port, "master", "br0")
    _ip("-n", t.lan, "link", "set", h.port, "up")
    _ip("-n", h.namespace, "addr", "add", f"{h.address}/24", "dev", h.veth)
    _ip("-n", h.namespace, "link", "set", h.veth, "up")
    bound_backoff(h.namespace)


#: Guests (`usvcosim netns-host`: a participant on a host of its own) get addresses from here up.
GUEST_BASE = 100
GUEST_MAX = 50


def guest_host(t: Topology, n: int) -> Host:
    """The n-th guest host's names and address."""
    return Host(f"guest{n}", f"{t.tag}-g{n}", f"{SUBNET}.{GUEST_BASE + n}", f"{t.tag}g{n}", f"{t.tag}q{n}")


def add_guest(t: Topology) -> Host:
    """A host of its own for a participant that joins the run (a HIL rig, a COLAV computer), on the run's
    LAN at the first free guest address; removed with the run's hosts (`destroy`) or by `remove_guest`."""
    present = set(existing())
    for n in range(GUEST_MAX):
        h = guest_host(t, n)
        if h.namespace not in present:
            try:
                _attach(t, h)
            except Exception:
                remove_guest(h)
                raise
            return h
    raise InputError(f"run {t.run_id} has {GUEST_MAX} guest hosts already")


def remove_guest(h: Host) -> None:
    """A guest's processes stopped and its namespace removed (its veth, and the bridge's end, with it)."""
    _remove([h.namespace] if h.namespace in existing() else [])


#: The longest a host's TCP waits between retransmissions (Linux's default: 120 s). A link cut for c seconds
#: otherwise stalls for up to 2c (each retransmission waits twice the last): with this bound, c + 1 s.
RTO_MAX_MS = 1000


def bound_backoff(namespace: str) -> None:
    """TCP's retransmission backoff bounded in `namespace` (net.ipv4.tcp_rto_max_ms, Linux 6.15+; each network
    namespace has its own), as a deployment over a radio tunes it; on an older kernel it stays unbounded."""
    knob = "net.ipv4.tcp_rto_max_ms"
    subprocess.run(["ip", "netns", "exec", namespace, "sysctl", "-qw", f"{knob}={RTO_MAX_MS}"], capture_output=True)


def limit(t: Topology, host: str, kbps: float) -> None:
    """A token bucket of `kbps` on the host's link, both ways (its veth's egress is its uplink, the bridge
    port's its downlink): a burst of 10 ms at the rate (at least 2 KB), 200 ms of queue."""
    h = t.hosts[host]
    burst = max(2048, int(kbps * 1000 / 8 * 0.01))
    for ns, dev in ((h.namespace, h.veth), (t.lan, h.port)):
        subprocess.run(["ip", "netns", "exec", ns, "tc", "qdisc", "replace", "dev", dev, "root", "tbf", "rate",
                        f"{kbps}kbit", "burst", str(burst), "latency", "200ms"], check=True, capture_output=True)


def set_link(t: Topology, host: str, up: bool) -> None:
    """A host's link cut or joined again: the radio out of range, and back. Its port leaves the bridge (the
    interfaces stay up: what it sends is lost, as over a radio, not refused as by an unplugged cable)."""
    port = t.hosts[host].port
    _ip("-n", t.lan, "link", "set", port, *(("master", "br0") if up else ("nomaster",)))


def pids(namespace: str) -> list[int]:
    proc = subprocess.run(["ip", "netns", "pids", namespace], capture_output=True, text=True)
    return [int(p) for p in proc.stdout.split()] if proc.returncode == 0 else []


def destroy(t: Topology, grace_s: float = 3.0) -> None:
    """Every process in the run's namespaces stopped (SIGTERM, then SIGKILL after `grace_s`), then the
    namespaces removed (their veths with them). Safe to call twice, and on a half-made topology."""
    present = set(existing())
    spaces = [ns for ns in t.namespaces() if ns in present]
    _remove(spaces + [ns for ns in present if ns.startswith(f"{t.tag}-g")], grace_s)  # its guests' too


def _remove(spaces: list[str], grace_s: float = 3.0) -> None:
    """Every process in `spaces` stopped (SIGTERM, then SIGKILL after `grace_s`), then the namespaces removed."""
    for sig, wait in ((signal.SIGTERM, grace_s), (signal.SIGKILL, 1.0)):
        alive = [p for ns in spaces for p in pids(ns)]
        for p in alive:
            try:
                os.kill(p, sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + wait
        while alive and time.monotonic() < deadline:
            alive = [p for ns in spaces for p in pids(ns)]
            time.sleep(0.05)
    for ns in spaces:
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)


def existing() -> list[str]:
    """The network namespaces on this machine (`ip netns list`)."""
    proc = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True)
    return [line.split()[0] for line in proc.stdout.splitlines() if line.strip()]
