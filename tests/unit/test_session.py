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
