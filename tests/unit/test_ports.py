"""free_port hands out loopback ports the kernel never gives an outgoing connection, so a service's
listener cannot lose its port to another session's connect between the runner's choice and the bind."""

from __future__ import annotations

import socket

from usvcosim.services.runtime.session import _ephemeral_range, free_port


def test_free_ports_are_outside_the_ephemeral_range_and_bindable():
    lo, hi = _ephemeral_range()
    ports = {free_port() for _ in range(50)}
    assert len(ports) > 40  # random, not one port again and again
    for port in ports:
        assert not lo <= port <= hi, port
    with socket.socket() as s:
        s.bind(("127.0.0.1", ports.pop()))
