"""The run's Zenoh sessions as services.runtime.session configures them, on loopback."""

from __future__ import annotations

import multiprocessing as mp
from pathlib import Path

import pytest
from procs import in_spawned

SHM = Path("/dev/shm")
BIG = 16_384  # bytes: above Zenoh's shared-memory threshold (3,072 by default)


def _router_and_two_peers(out: mp.Queue) -> None:  # type: ignore[type-arg]
    import time

    import zenoh

    from usvcosim.services.runtime.session import configure_runtime, free_ports, peer_config, publisher, router_config

    configure_runtime()
    router_port, a_port, b_port = free_ports(3)
    router = f"tcp/127.0.0.1:{router_port}"
    got: list[int] = []
    with zenoh.open(router_config(router)), \
            zenoh.open(peer_config(router, listen=f"tcp/127.0.0.1:{b_port}")) as b:
        b.declare_subscriber("shm/test", lambda s: got.append(len(s.payload.to_bytes())))
        with zenoh.open(peer_config(router, listen=f"tcp/127.0.0.1:{a_port}",
                                    peers=[f"tcp/127.0.0.1:{b_port}"])) as a:
            pub = publisher(a, "shm/test")
            deadline = time.monotonic() + 10
            while len(got) < 3 and time.monotonic() < deadline:
                pub.put(bytes(BIG))
                time.sleep(0.05)
    out.put(got)


@pytest.mark.skipif(not SHM.is_dir(), reason="no /dev/shm on this host")
def test_sessions_never_use_shared_memory():
    """Zenoh's shared-memory transport (on by default) copies every payload above 3 KB into a 16 MiB
    pool that it makes and faults in on first use, inside the publishing thread's put: 5-7 ms of CPU on
    the first such message of a run (a realtime service's first Telemetry), measured. The run's
    sessions turn it off; big messages still arrive, over TCP, and no pool file appears."""
    before = set(SHM.glob("*.zenoh"))
    got = in_spawned(_router_and_two_peers)
    assert got[:3] == [BIG] * 3
    assert set(SHM.glob("*.zenoh")) - before == set()


def _open_linked_sessions(out: mp.Queue) -> None:  # type: ignore[type-arg]
    import zenoh

    from usvcosim.services.runtime.session import configure_runtime, free_ports, open_linked, peer_config, router_config

    configure_runtime()
    router_port, b_port = free_ports(2)
    router = f"tcp/127.0.0.1:{router_port}"
    seen = []
    with zenoh.open(router_config(router)):
        with open_linked(peer_config(router, listen=f"tcp/127.0.0.1:{b_port}"), wait_s=30) as b:
            to_b = [f"tcp/127.0.0.1:{b_port}"]
            for _ in range(5):  # a peer told to link to b, and a client
                for conf, peers in ((peer_config(router, listen="tcp/127.0.0.1:0", peers=to_b), 1),
                                    (peer_config(router), 0)):
                    with open_linked(conf, peers, wait_s=30) as s:
                        info = s.info
                        seen.append((len(list(info.routers_zid())), len(list(info.peers_zid())) >= peers))
            seen.append((len(list(b.info.routers_zid())), True))
    out.put(seen)


def test_an_opened_session_is_linked_when_open_linked_returns():
    """Zenoh's open no longer waits out scouting's 500 ms delay (scouting is off; a process of six
    services took 3 s to start); open_linked returns once the router link and the links to the peers it
    was told of are up (an open that returned before its router link lost a put made right then)."""
    assert in_spawned(_open_linked_sessions) == [(1, True)] * 11
