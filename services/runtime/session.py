"""Zenoh session configuration: the runner hosts the router, services are peers.

Lessons baked in (zenoh-python 1.10): explicit tcp/127.0.0.1 endpoints; multicast scouting off so
parallel runs never meet; every peer that connects to the router also listens, or since 1.9 it
silently receives nothing; lockstep publishers use CongestionControl.BLOCK (DROP lost bursts).
"""

from __future__ import annotations

import json
import os
import socket

import zenoh

LOCALHOST = "127.0.0.1"

#: Zenoh's tokio pools, trimmed for many small processes on few cores (set before the first
#: zenoh.open; a user's own ZENOH_RUNTIME wins). Measured here: ~10 % more lockstep steps/s.
RUNTIME_ENV = "(rx: (handover: app), net: (handover: app), acc: (handover: app), app: (worker_threads: 1), " \
    "tx: (worker_threads: 1))"


def configure_runtime() -> None:
    os.environ.setdefault("ZENOH_RUNTIME", RUNTIME_ENV)


def free_port() -> int:
    """A TCP port free on loopback right now (a fresh one per run)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((LOCALHOST, 0))
        return s.getsockname()[1]


def _base(mode: str) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "true")
    return conf


def router_config(listen: str) -> zenoh.Config:
    """The runner's in-process router listening on `listen` (e.g. tcp/127.0.0.1:7447)."""
    conf = _base("router")
    conf.insert_json5("listen/endpoints", json.dumps([listen]))
    return conf


def peer_config(connect: str, listen_host: str | None = None) -> zenoh.Config:
    """A service peer: connects to the router and listens on an ephemeral port of its own.

    USVCOSIM_LISTEN_HOST sets the listening address (0.0.0.0 in containers); USVCOSIM_ZENOH_MODE=client
    routes everything through the router instead (hosts that cannot reach each other's peers)."""
    mode = os.environ.get("USVCOSIM_ZENOH_MODE", "peer")
    if mode not in ("peer", "client"):
        raise ValueError(f"USVCOSIM_ZENOH_MODE must be peer or client, not {mode!r}")
    conf = _base(mode)
    conf.insert_json5("connect/endpoints", json.dumps([connect]))
    if mode == "peer":
        host = listen_host or os.environ.get("USVCOSIM_LISTEN_HOST", LOCALHOST)
        conf.insert_json5("listen/endpoints", json.dumps([f"tcp/{host}:0"]))
    return conf


def publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    """Reliable, blocking publisher: no message of a lockstep run may be dropped. Not express, so
    messages published back to back (the states of a central plant) share one frame and wake their
    receivers once; a lone message still leaves at once (round trip unchanged, measured)."""
    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK, express=False)
