"""The live sink: a Foxglove WebSocket server (foxglove-sdk) in its own logging context. Channels:
`/scene` (foxglove.SceneUpdate) and every bus key as JSON with its message type's JSON Schema, the
same channels as recording.mcap. Each channel gets at most `rate_hz` messages per second of wall
time; the SDK keeps a bounded backlog per client and drops the oldest, so a slow viewer loses
frames, never the run's time. A channel that nobody subscribes to costs one dictionary look-up."""

from __future__ import annotations

import logging
import time

import foxglove
from foxglove.channels import SceneUpdateChannel
from foxglove.messages import SceneUpdate

from usvcosim.contracts.messages import DeadlineMiss, Message
from usvcosim.services.channels import BusChannels
from usvcosim.services.scene import SCENE_TOPIC

log = logging.getLogger("usvcosim.live")


class LiveServer:
    def __init__(self, host: str, port: int, rate_hz: float, name: str = "usvcosim"):
        self._context = foxglove.Context()
        self.server = foxglove.start_server(name=name, host=host, port=port, context=self._context,
                                            message_backlog_size=256)
        self.address = f"ws://{host}:{self.server.port}"
        log.info("live view on %s (Foxglove or Lichtblick: open a connection to it)", self.address)
        self._period_s = 1.0 / rate_hz
        self._scene = SceneUpdateChannel(SCENE_TOPIC, context=self._context)
        self._bus = BusChannels(self._context)
        self._last: dict[str, float] = {}

    def _due(self, key: str) -> bool:
        now = time.monotonic()
        if now - self._last.get(key, -1e9) < self._period_s:
            return False
        self._last[key] = now
        return True

    def message(self, key: str, message: Message, payload: bytes | None) -> None:
        if not isinstance(message, DeadlineMiss) and not self._due(key):  # an event is never left out
            return
        self._bus.log(key, message, payload)

    def scene_due(self) -> bool:
        return self._due(SCENE_TOPIC)

    def scene(self, update: SceneUpdate, sim_time_s: float) -> None:
        self._scene.log(update, log_time=int(round(sim_time_s * 1e9)))

    def close(self) -> None:
        self.server.stop()
