"""The traffic service kind: obstacles moving by (3.20), ground truth and sensed tracks."""

from __future__ import annotations

from usvcosim.contracts.topology import traffic_instances
from usvcosim.services.kinds import BuildContext, ServiceKind
from usvcosim.services.traffic.core import TrafficCore


def build(ctx: BuildContext) -> TrafficCore:
    return TrafficCore(ctx.scenario, ctx.run_id, ctx.instance)


KIND = ServiceKind(core=TrafficCore, order=10, instances=traffic_instances, build=build,
                   description="obstacles (3.20) and the tracks the sensors see")
