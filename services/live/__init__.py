"""The live view kind: an observer that serves the run to Foxglove (or Lichtblick) over WebSocket."""

from __future__ import annotations

from usvcosim.contracts.topology import live_instances
from usvcosim.services.kinds import BuildContext, ServiceKind
from usvcosim.services.live.core import LiveCore


def build(ctx: BuildContext) -> LiveCore:
    """The server starts here, in the live service's process (in-process: the run's own, or the observer
    process it starts for it)."""
    from usvcosim.services.live.server import LiveServer

    out = ctx.scenario.output
    return LiveCore(ctx.scenario, ctx.run_id, LiveServer(out.live_host, out.live_port, out.live_rate_hz,
                                                         name=f"usvcosim {ctx.run_id}"), ctx.instance)


KIND = ServiceKind(core=LiveCore, order=95, instances=live_instances, build=build,
                   description="a Foxglove live server: the scene and every bus topic (an observer)")
