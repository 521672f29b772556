"""free_port hands out loopback ports the kernel never gives an outgoing connection, so a service's
listener cannot lose its port to another session's connect between the runner's choice and the bind."""

from __future__ import annotations

import socket

from usvcosim.services.runtime.session import _ephemeral_range, free_port, free_ports


def test_free_ports_are_outside_the_ephemeral_range_and_bindable():
    lo, hi = _ephemeral_range()
    ports = {free_port() for _ in range(50)}
    assert len(ports) > 40  # random, not one port again and again
    for port in ports:
        assert not lo <= port <= hi, port
    with socket.socket() as s:
        s.bind(("127.0.0.1", ports.pop()))


def test_one_draw_never_hands_out_a_port_twice():
    """A run draws its router's port and every listener's at once: drawn one by one, two of a run's
    nine could be the same port (a service then fails with "Address already in use")."""
    for _ in range(20):
        ports = free_ports(300)
        assert len(set(ports)) == 300
