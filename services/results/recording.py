"""Read recording.mcap back, also one that was cut short (a recorder killed, a full disk): every
message of the chunks that were written whole, in order."""

from __future__ import annotations

import json
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader


def read_messages(path: str | Path) -> Iterator[tuple[Channel, Message]]:
    """(channel, message) for every message that can be read, stopping quietly where the file ends
    mid-record."""
    channels: dict[int, Channel] = {}
    with open(path, "rb") as f:
        reader = StreamReader(f, skip_magic=False)
        try:
            for record in reader.records:
                if isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message) and record.channel_id in channels:
                    yield channels[record.channel_id], record
        except (McapError, EOFError, ValueError, OSError, struct.error):  # struct.error: a length field cut short
            return


@dataclass
class ServiceTiming:
    """One service's step timing as recorded (`/timing/<service>`), in step order."""

    t_s: list[float] = field(default_factory=list)
    compute_ms: list[float] = field(default_factory=list)
    wait_ms: list[float] = field(default_factory=list)


@dataclass
class TimingRecord:
    services: dict[str, ServiceTiming] = field(default_factory=dict)
    misses: list[tuple[float, list[str]]] = field(default_factory=list)  # (t_s, services late)


def read_timing(path: str | Path) -> TimingRecord:
    """The timing telemetry of a recording (services.channels): per service and step the compute time and
    the input wait, and the deadline-miss events."""
    from usvcosim.services.channels import TIMING_PREFIX

    out = TimingRecord()
    rows: dict[str, list[tuple[int, float, float, float]]] = {}
    for channel, message in read_messages(path):
        if channel.topic.startswith(TIMING_PREFIX):
            r = json.loads(message.data)
            rows.setdefault(channel.topic[len(TIMING_PREFIX):], []).append(
                (r["step"], r["t_s"], r["compute_ms"], r["wait_ms"]))
        elif channel.topic.endswith("/deadline_miss"):
            r = json.loads(message.data)
            out.misses.append((r["header"]["sim_time_s"], list(r["services"])))
    for service, values in sorted(rows.items()):
        st = out.services[service] = ServiceTiming()
        for _, t, c, w in sorted(set(values)):
            st.t_s.append(t)
            st.compute_ms.append(c)
            st.wait_ms.append(w)
    return out


def is_complete(path: str | Path) -> bool:
    """Whether the file ends with a footer (finalised by its writer)."""
    try:
        from mcap.reader import make_reader

        with open(path, "rb") as f:
            make_reader(f).get_summary()
        return True
    except Exception:
        return False


def count_by_topic(path: str | Path) -> dict[str, Any]:
    counts: dict[str, int] = {}
    for channel, _ in read_messages(path):
        topic = channel.topic.rsplit("/", 1)[-1]
        counts[topic] = counts.get(topic, 0) + 1
    return counts
