"""The recorder's files: timeseries.csv (flushed at least every FLUSH_S of wall time, so a run that
dies loses at most that much) and recording.mcap (every bus message, JSON channels with their JSON
Schema, opens in Foxglove)."""

from __future__ import annotations

import json
import time
from pathlib import Path

from usvcosim.contracts.messages import Message

FLUSH_S = 0.2  # a flush per row cost 127 µs, a third of the recorder's time per step


class RecordingWriter:
    def __init__(self, out_dir: str | Path, columns: list[str], metadata: dict[str, str] | None = None,
                 mcap: bool = True):
        self.out = Path(out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        self._csv = open(self.out / "timeseries.csv", "w", newline="")
        self._csv.write(",".join(columns) + "\n")
        self._csv.flush()
        self._flushed = time.monotonic()
        self._mcap_file = None
        self._writer = None
        self._schemas: dict[type, int] = {}
        self._channels: dict[str, int] = {}
        if mcap:
            from mcap.writer import Writer

            self._mcap_file = open(self.out / "recording.mcap", "wb")
            self._writer = Writer(self._mcap_file, chunk_size=256 * 1024)
            self._writer.start(profile="", library="usvcosim")
            if metadata:
                self._writer.add_metadata("usvcosim", metadata)

    def row(self, values: list[str]) -> None:
        self._csv.write(",".join(values) + "\n")
        now = time.monotonic()
        if now - self._flushed >= FLUSH_S:
            self._csv.flush()
            self._flushed = now

    def message(self, key: str, message: Message, payload: bytes) -> None:
        if self._writer is None:
            return
        cls = type(message)
        schema_id = self._schemas.get(cls)
        if schema_id is None:
            schema = json.dumps(cls.model_json_schema()).encode()
            schema_id = self._writer.register_schema(name=cls.__name__, encoding="jsonschema", data=schema)
            self._schemas[cls] = schema_id
        channel_id = self._channels.get(key)
        if channel_id is None:
            channel_id = self._writer.register_channel(topic=key, message_encoding="json", schema_id=schema_id)
            self._channels[key] = channel_id
        h = message.header
        self._writer.add_message(channel_id=channel_id, log_time=int(round(h.sim_time_s * 1e9)),
                                 publish_time=h.sent_ns, data=payload, sequence=h.seq % (1 << 32))

    def close(self) -> None:
        """Finish the MCAP (its summary and footer) and close both files; each is tried even when the
        other fails (a full disk), and the first failure is raised afterwards."""
        errors: list[OSError] = []
        for step in (self._finish_mcap, self._csv.close):
            try:
                step()
            except OSError as exc:
                errors.append(exc)
        if errors:
            raise errors[0]

    def _finish_mcap(self) -> None:
        writer, self._writer = self._writer, None
        f, self._mcap_file = self._mcap_file, None
        try:
            if writer is not None:
                writer.finish()
        finally:
            if f is not None:
                f.close()
