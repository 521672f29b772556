"""A service's timing telemetry between two Telemetry messages: each step's compute time of step() and
its input wait, and the deliveries its link policy logged (services.runtime.links). Pure bookkeeping;
the adapter times, publishes and decides when (contracts.messages.Telemetry)."""

from __future__ import annotations

from usvcosim.contracts.messages import Delivery, Header, StepTiming, Telemetry
from usvcosim.services.runtime.links import LinkPolicy

#: Realtime: steps per Telemetry message (one message a second at 10 Hz; lockstep: one per `done`).
TELEMETRY_EVERY = 10


class StepTelemetry:
    def __init__(self, service: str, host: str, step_s: float, links: LinkPolicy | None):
        self.service = service
        self.host = host
        self.step_s = step_s
        self.links = links
        self._steps: list[tuple[int, int, int]] = []  # (step, compute ns, wait ns)
        if links is not None:
            links.deliveries = []  # the policy logs every delivery from now on

    def stepped(self, k: int, compute_ns: int, wait_ns: int) -> None:
        self._steps.append((k, compute_ns, wait_ns))

    def due(self, realtime: bool, k: int, final_step: int) -> bool:
        """On a report step: lockstep always, realtime every TELEMETRY_EVERY steps and at the ends."""
        return not realtime or k == 0 or k == final_step or len(self._steps) >= TELEMETRY_EVERY

    def take(self, header: Header) -> Telemetry:
        """What was gathered since the last take, as one message; the buffers start again."""
        h = self.step_s
        steps = [StepTiming(step=s, t_s=round(s * h, 9), compute_ms=c / 1e6, wait_ms=w / 1e6)
                 for s, c, w in self._steps]
        deliveries = []
        if self.links is not None and self.links.deliveries:
            deliveries = [Delivery(link=link, key=key, stamp=used, step=step, t_s=round(step * h, 9),
                                   latency_ms=ms, transport_ms=tr)
                          for link, key, used, step, ms, tr in self.links.deliveries]
            self.links.deliveries = []
        self._steps = []
        return Telemetry(header=header, service=self.service, host=self.host, steps=steps, deliveries=deliveries)
