"""Read recording.mcap back, also one that was cut short (a recorder killed, a full disk): every
message of the chunks that were written whole, in order."""

from __future__ import annotations

from collections.abc import Iterator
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
        except (McapError, EOFError, ValueError, OSError):
            return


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
