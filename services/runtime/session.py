"""Zenoh session configuration: the runner hosts the router, services are peers linked to each other
directly.

Lessons baked in (zenoh-python 1.10): explicit tcp/127.0.0.1 endpoints; shared memory off; multicast scouting and
gossip off, so parallel runs never meet and nobody links to a session the runner did not introduce:
each service listens on an endpoint the runner chose and connects to the router and to the services
started before it (services.runtime.security: every listener authenticates); lockstep publishers use
CongestionControl.BLOCK (DROP lost bursts).
"""

from __future__ import annotations

import json
import os
import random
import re
import socket
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

import zenoh

from usvcosim.contracts import topics
from usvcosim.contracts.errors import InputError
from usvcosim.services.runtime.security import read_credentials

LOCALHOST = "127.0.0.1"

#: Zenoh's tokio pools, trimmed for many small processes on few cores (set before the first
#: zenoh.open; a user's own ZENOH_RUNTIME wins). Measured here: ~10 % more lockstep steps/s.
RUNTIME_ENV = "(rx: (handover: app), net: (handover: app), acc: (handover: app), app: (worker_threads: 1), " \
    "tx: (worker_threads: 1))"


def configure_runtime(trimmed: bool = True) -> None:
    """Zenoh's runtime sized for the run (`trimmed`: RUNTIME_ENV; a standalone router keeps Zenoh's own
    pools: one thread that receives and forwards every link's messages would stall them all while it waits
    for a congested link to take a blocking message); with RUST_LOG set (e.g. RUST_LOG=zenoh=debug), Zenoh's
    own log to the process's stderr (a service's log file)."""
    if trimmed:
        os.environ.setdefault("ZENOH_RUNTIME", RUNTIME_ENV)
    elif os.environ.get("ZENOH_RUNTIME") == RUNTIME_ENV:  # inherited from the runner that started it
        del os.environ["ZENOH_RUNTIME"]
    if os.environ.get("RUST_LOG"):
        zenoh.init_log_from_env_or("error")


#: Where free_port looks when the kernel's ephemeral range cannot be read (Linux's default range).
DEFAULT_EPHEMERAL = (32768, 60999)


def _ephemeral_range() -> tuple[int, int]:
    try:
        lo, hi = (int(x) for x in open("/proc/sys/net/ipv4/ip_local_port_range").read().split())
        return lo, hi
    except (OSError, ValueError):
        return DEFAULT_EPHEMERAL


def free_ports(n: int) -> list[int]:
    """`n` distinct TCP ports free on loopback right now (fresh ones per run), outside the kernel's
    ephemeral range: a port that bind(0) hands out can be taken, before the service that was given it
    listens, by any outgoing connection of the run's other sessions (seen: "Address already in use" for
    a plant's listener under load); the kernel never picks a port outside that range for a connection.
    Every port stays bound until all `n` are chosen, so one run never gets a port twice (a run's router
    and its eight listeners drawn one by one shared a port in about one run of 400: seen in CI)."""
    lo, hi = _ephemeral_range()
    spans = [(s, e) for s, e in ((10000, lo - 1), (hi + 1, 65535)) if e - s >= 1000]
    rng = random.SystemRandom()
    with ExitStack() as held:
        ports: list[int] = []
        for _ in range(200 + 10 * n):
            if len(ports) == n:
                break
            start, end = rng.choices(spans, weights=[e - s for s, e in spans])[0] if spans else (1024, 65535)
            sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            try:
                sock.bind((LOCALHOST, rng.randint(start, end)))
            except OSError:
                sock.close()
                continue
            ports.append(held.enter_context(sock).getsockname()[1])
        while len(ports) < n:  # a crowded machine: any free port (distinct: each stays bound)
            sock = held.enter_context(socket.socket(socket.AF_INET, socket.SOCK_STREAM))
            sock.bind((LOCALHOST, 0))
            ports.append(sock.getsockname()[1])
        return ports


def free_port() -> int:
    """One port of free_ports."""
    return free_ports(1)[0]


ENDPOINT = re.compile(r"^(tcp|udp|tls|quic)/(\[[0-9a-fA-F:.]+\]|[A-Za-z0-9.\-]+):(\d{1,5})$")


def check_endpoint(endpoint: str) -> str:
    """A Zenoh locator like tcp/127.0.0.1:7447; ValueError naming it otherwise."""
    m = ENDPOINT.match(endpoint)
    if m is None or not 0 < int(m.group(3)) < 65536:
        raise InputError(f"{endpoint!r} is not a Zenoh endpoint (write it as tcp/HOST:PORT, e.g. tcp/127.0.0.1:7447)")
    return endpoint


def reachable(endpoint: str, timeout_s: float = 2.0) -> str | None:
    """None if a TCP connection to `endpoint` opens within timeout_s, else why not."""
    m = ENDPOINT.match(check_endpoint(endpoint))
    assert m is not None
    host = m.group(2).strip("[]")
    try:
        with socket.create_connection((host, int(m.group(3))), timeout=timeout_s):
            return None
    except OSError as exc:
        return exc.strerror or str(exc)


#: How long a participant waits for a router to listen at its endpoint: compose starts the router's
#: container first but not ready, and a Python participant is up in ~0.5 s; a mistyped endpoint is
#: said within this (the same as the connect timeout of a session that must not wait, `fail_fast`).
ROUTER_WAIT_S = 5.0


def wait_for_router(endpoint: str, timeout_s: float = ROUTER_WAIT_S,
                    waiting: Callable[[str], None] | None = None) -> str | None:
    """None once a TCP connection to `endpoint` opens, asked every 0.2 s for up to `timeout_s`; else why
    not, the last time. `waiting(why)` is told once, at the first refusal. Compose starts the router's
    container with everyone else's: a participant may be up before the router listens."""
    deadline = time.monotonic() + timeout_s
    told = False
    while True:
        why = reachable(endpoint, timeout_s=min(2.0, max(deadline - time.monotonic(), 0.1)))
        if why is None or time.monotonic() >= deadline:
            return why
        if waiting is not None and not told:
            waiting(why)
            told = True
        time.sleep(0.2)


def _base(mode: str) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    # Zenoh's shared memory (on by default) copies every payload above 3 KB into a 16 MiB pool it makes
    # and faults in on first use, inside the publishing thread's put: 5-7 ms of CPU (~2,650 page faults)
    # on a run's first such message, a realtime service's first full Telemetry. The run's messages are
    # a few KB at most and loopback TCP carries them in well under that.
    conf.insert_json5("transport/shared_memory/enabled", "false")
    # Zenoh's open otherwise waits out scouting's delay, 500 ms, with scouting off (the router, and each
    # session of a process of six services: 3 s to start); open_linked waits for the links themselves
    conf.insert_json5("scouting/delay", "0")
    return conf


def router_config(listen: str | Sequence[str], auth: dict[str, str] | None = None, acl: dict[str, Any] | None = None,
                  connect: Sequence[str] = (), patience_s: float | None = None) -> zenoh.Config:
    """A router listening on `listen` (e.g. tcp/127.0.0.1:7447; the runner's in-process one, or `usvcosim
    router`), with the run's authentication (usrpwd: its user, password, dictionary) and access control,
    linked to the routers of `connect` (a vessel's router to the shore's: tried again until they answer).

    `patience_s`: how long a link may carry nothing before Zenoh gives it up - its lease, and how long a
    blocking message may wait to be sent (Zenoh's defaults: 10 s and 5 s). A radio that drops out for a few
    seconds stalls TCP for about twice as long (its retransmissions back off): a run across hosts waits
    that out, and its barrier timeout, not Zenoh, says when a host is gone."""
    conf = _base("router")
    if patience_s is not None:
        conf.insert_json5("transport/link/tx/lease", str(int(patience_s * 1000)))
        conf.insert_json5("transport/link/tx/queue/congestion_control/block/wait_before_close",
                          str(int(patience_s * 1_000_000)))
    conf.insert_json5("listen/endpoints", json.dumps([listen] if isinstance(listen, str) else list(listen)))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
        conf.insert_json5("connect/retry", '{"period_init_ms": 50, "period_max_ms": 1000, "period_increase_factor": 2}')
    if auth:
        conf.insert_json5("transport/auth/usrpwd", json.dumps(auth))
    if acl:
        conf.insert_json5("access_control", json.dumps(acl))
    return conf


def peer_config(connect: str, credentials: str | Path | None = None, listen: str | None = None,
                peers: Sequence[str] = (), fail_fast: bool = False) -> zenoh.Config:
    """A service's session: connects to the router (and to `peers`, the services started before it) and,
    when `listen` is given, listens there as a peer; without, a client of the router. `credentials`: the
    JSON file with its user, password (and, for a peer, the dictionary its listener checks).

    USVCOSIM_ZENOH_MODE=client makes it a client whatever was asked (hosts that cannot reach each other);
    USVCOSIM_LISTEN_HOST sets the listening address of a hand-started peer (0.0.0.0 in containers)."""
    mode = os.environ.get("USVCOSIM_ZENOH_MODE") or ("peer" if listen else "client")
    if mode not in ("peer", "client"):
        raise InputError(f"USVCOSIM_ZENOH_MODE must be peer or client, not {mode!r}")
    conf = _base(mode)
    conf.insert_json5("connect/endpoints", json.dumps([connect, *(peers if mode == "peer" else ())]))
    if mode == "peer":
        host = os.environ.get("USVCOSIM_LISTEN_HOST")
        conf.insert_json5("listen/endpoints", json.dumps([listen or f"tcp/{host or LOCALHOST}:0"]))
        if listen is None:  # a peer by USVCOSIM_ZENOH_MODE, outside the runner's mesh (compose): the others'
            conf.insert_json5("scouting/gossip/enabled", "true")  # locators come from the router's gossip
    if credentials is not None:
        conf.insert_json5("transport/auth/usrpwd", json.dumps(read_credentials(credentials, peer=mode == "peer")))
    if fail_fast:
        conf.insert_json5("connect/exit_on_failure", "true")
        conf.insert_json5("connect/timeout_ms", str(int(ROUTER_WAIT_S * 1000)))
    # a service's peers start at the same time as it: a link tried before the peer listens is tried
    # again after 50 ms, doubling to 1 s (Zenoh's default: 1 s, doubling to 4 s, which the run's first
    # step waited out)
    conf.insert_json5("connect/retry", '{"period_init_ms": 50, "period_max_ms": 1000, "period_increase_factor": 2}')
    return conf


def runner_on_bus(session: zenoh.Session, run_id: str, timeout_s: float) -> bool:
    """Whether the run's runner has declared its liveliness token, asked until `timeout_s` has passed
    (0: asked once)."""
    key = topics.alive(run_id, "runner")
    deadline = time.monotonic() + timeout_s
    while True:
        left = deadline - time.monotonic()
        if any(reply.ok is not None for reply in session.liveliness().get(key, timeout=min(1.0, max(left, 0.2)))):
            return True
        if left <= 0:
            return False
        time.sleep(min(0.1, max(left, 0.0)))


#: The longest open_linked waits for a session's links: Zenoh's own scouting delay, what every open
#: used to wait (a run still starts if a link comes up later: the step-0 barrier waits for every route).
LINK_WAIT_S = 0.5


def open_linked(conf: zenoh.Config, peers: int = 0, wait_s: float = LINK_WAIT_S) -> zenoh.Session:
    """zenoh.open, returned once a peer's or client's session is linked to a router and, a peer, to
    `peers` peers (the services it was told to connect to), or after `wait_s`; a router's at once.
    Measured on loopback: linked within 1-2 ms; without the wait, an open returned before its router
    link in 4 of 20 and a put made right then was lost."""
    session = zenoh.open(conf)
    mode = json.loads(conf.get_json("mode"))
    if mode == "router":
        return session
    if mode != "peer":
        peers = 0
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        info = session.info
        if next(iter(info.routers_zid()), None) is not None and len(list(info.peers_zid())) >= peers:
            break
        time.sleep(0.001)
    return session


@contextmanager
def runner_session(conf: zenoh.Config, run_id: str) -> Iterator[zenoh.Session]:
    """The runner's session on the run's bus (open_linked), its liveliness token declared for as long as it
    is used: the services wait for it before they build anything (runner_on_bus)."""
    with open_linked(conf) as session:
        token = session.liveliness().declare_token(topics.alive(run_id, "runner"))
        try:
            yield session
        finally:
            token.undeclare()


def publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    """Reliable, blocking publisher: no message of a lockstep run may be dropped. Not express, so
    messages published back to back (the states of a central plant) share one frame and wake their
    receivers once; a lone message still leaves at once (round trip unchanged, measured)."""
    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK, express=False)
