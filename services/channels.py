"""The Foxglove channels of a run, one definition for the recording (services.recorder.writer) and the
live view (services.live.server): every bus key as JSON with its message type's JSON Schema, and the
timing telemetry unrolled into one record per step, per delivered message and per clock probe, so
Foxglove's Plot panel draws them over the run's time:

* `/timing/<service>`           contracts.messages.StepTiming: compute time of step() and input wait;
* `/latency/<service>/<link>`   contracts.messages.Delivery: emulated and transport latency of every
                                message delivered over an emulated link;
* `/clock/<service>`            contracts.messages.HostClock: the service's clock offset to the runner.

Deadline misses are their own bus key (`.../clock/_/deadline_miss`). Every record is logged at its
simulated time, the clock of the recording and the live view.
"""

from __future__ import annotations

import json
from collections.abc import Iterator

import foxglove
from pydantic import BaseModel

from usvcosim.contracts.messages import ClockOffsets, Message, Telemetry, encode

TIMING_PREFIX = "/timing/"
LATENCY_PREFIX = "/latency/"
CLOCK_PREFIX = "/clock/"


def json_schema(cls: type[BaseModel]) -> foxglove.Schema:
    """A contract's JSON Schema as a Foxglove channel schema (the MCAP's and the live view's)."""
    return foxglove.Schema(name=cls.__name__, encoding="jsonschema", data=json.dumps(cls.model_json_schema()).encode())


def _ns(t_s: float) -> int:
    return int(round(t_s * 1e9))


def telemetry_records(message: Message) -> Iterator[tuple[str, int, BaseModel]]:
    """(channel, log time in ns, record) for each record a telemetry message holds (none for others)."""
    if isinstance(message, Telemetry):
        for st in message.steps:
            yield f"{TIMING_PREFIX}{message.service}", _ns(st.t_s), st
        for d in message.deliveries:
            yield f"{LATENCY_PREFIX}{message.service}/{d.link}", _ns(d.t_s), d
    elif isinstance(message, ClockOffsets):
        for c in message.clocks:
            yield f"{CLOCK_PREFIX}{c.service}", _ns(message.header.sim_time_s), c


class BusChannels:
    """One Foxglove JSON channel per bus key in `context`, made on the key's first message with its type's
    JSON Schema, plus the telemetry records' channels; logged at simulated time."""

    def __init__(self, context: foxglove.Context):
        self._context = context
        self._channels: dict[str, foxglove.Channel] = {}
        self._schemas: dict[type, foxglove.Schema] = {}

    def _channel(self, topic: str, cls: type[BaseModel]) -> foxglove.Channel:
        channel = self._channels.get(topic)
        if channel is None:
            schema = self._schemas.get(cls)
            if schema is None:
                schema = self._schemas[cls] = json_schema(cls)
            channel = self._channels[topic] = foxglove.Channel(topic, schema=schema, message_encoding="json",
                                                               context=self._context)
        return channel

    def log(self, key: str, message: Message, payload: bytes | None) -> None:
        """`payload`: the message's JSON as it crossed the bus (None in-process: encoded here)."""
        self._channel(key, type(message)).log(payload if payload is not None else encode(message),
                                              log_time=_ns(message.header.sim_time_s))
        if isinstance(message, Telemetry | ClockOffsets):
            for topic, log_time, record in telemetry_records(message):
                self._channel(topic, type(record)).log(record.__pydantic_serializer__.to_json(record),
                                                       log_time=log_time)

    def close(self) -> None:
        for channel in self._channels.values():
            channel.close()
