"""The live view kind: an observer that serves the run to Foxglove (or Lichtblick) over WebSocket."""

from __future__ import annotations

import errno
import socket

from usvcosim.contracts.overrides import ScenarioError
from usvcosim.contracts.scenario import Scenario
from usvcosim.services.kinds import BuildContext, ServiceKind
from usvcosim.services.live.core import LiveCore


def instances(scenario: Scenario) -> list[str]:
    """The live view's observer, when the scenario asks for one (`output.live`, `usvcosim run --live`)."""
    return ["live"] if scenario.output.live else []


def build(ctx: BuildContext) -> LiveCore:
    """The server starts here, in the live service's process (in-process: the run's own, or the observer
    process it starts for it)."""
    from usvcosim.services.live.server import LiveServer

    out = ctx.scenario.output
    return LiveCore(ctx.scenario, ctx.run_id, LiveServer(out.live_host, out.live_port, out.live_rate_hz,
                                                         name=f"usvcosim {ctx.run_id}"), ctx.instance)


def prepare(scenario: Scenario) -> Scenario:
    """The live server's port must be free: taken (another live view, another server), the run would
    start and its live service fail at step 0. Only "in use" is an error here: an address that is not
    this host's (the live service started on another host) is for that host's server to bind."""
    host, port = scenario.output.live_host, scenario.output.live_port
    try:
        family, kind, proto, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
        with socket.socket(family, kind, proto) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server binds: TIME_WAIT is no use
            probe.bind(address)
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise ScenarioError("scenario", [f"output.live_port: {host}:{port} is in use (another live view or "
                                             "server); choose a free one with --live-port"]) from None
    return scenario


KIND = ServiceKind(core=LiveCore, instances=instances, build=build, prepare=prepare,
                   description="a Foxglove live server: the scene and every bus topic (an observer)")
