"""The recorder's files: timeseries.csv (flushed at least every FLUSH_S of wall time, so a run that
dies loses at most that much) and recording.mcap (every bus message, JSON channels with their JSON
Schema, opens in Foxglove).

The MCAP is written by the Foxglove SDK's writer (Rust; 1.6 µs a message against 4.7 µs for the
pure-Python `mcap` writer, its zstd compression on a thread of its own) into a Python file object
of ours, so a write error (a full disk) is seen here: the SDK itself does not report one (it logs a
warning for each message it could not write, which `_SdkWriteErrors` keeps off the terminal)."""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any, BinaryIO

from foxglove.channels import SceneUpdateChannel
from foxglove.messages import SceneUpdate

from usvcosim.contracts.messages import Message
from usvcosim.contracts.timeseries import whole_rows
from usvcosim.services.channels import BusChannels
from usvcosim.services.scene import SCENE_TOPIC

FLUSH_S = 0.2  # a flush per row cost 127 µs, a third of the recorder's time per step
CHUNK_BYTES = 256 * 1024


SDK_LOGGER = "foxglove.log_sink_set"  # where the SDK logs a message its MCAP sink could not write


class _SdkWriteErrors(logging.Filter):
    """Drops the SDK's record of a message its MCAP writer could not write: the write error itself is
    the recorder's to report (`_Watched` keeps it, the recorder raises it, the run fails naming the
    recorder), and the SDK's record quotes Python's traceback of it, once and then once per message."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith("error logging message: McapError(")


def _quiet_sdk_write_errors() -> None:
    sdk = logging.getLogger(SDK_LOGGER)
    if not any(isinstance(f, _SdkWriteErrors) for f in sdk.filters):
        sdk.addFilter(_SdkWriteErrors())


class _Watched:
    """The file the SDK writes into: remembers the first OSError (the SDK swallows it)."""

    def __init__(self, f: BinaryIO):
        self.f = f
        self.error: OSError | None = None

    def _guard(self, fn: Any, *args: Any) -> Any:
        try:
            return fn(*args)
        except OSError as exc:
            self.error = self.error or exc
            raise

    def write(self, data: bytes | bytearray) -> int:
        return self._guard(self.f.write, data)

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._guard(self.f.seek, offset, whence)

    def flush(self) -> None:
        self._guard(self.f.flush)

    def tell(self) -> int:
        return self.f.tell()


class RecordingWriter:
    def __init__(self, out_dir: str | Path, columns: list[str], metadata: dict[str, str] | None = None,
                 mcap: bool = True):
        self.out = Path(out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        self._csv = open(self.out / "timeseries.csv", "w", newline="")
        self._csv.write(",".join(columns) + "\n")
        self._csv.flush()
        self._flushed = time.monotonic()
        self._file: _Watched | None = None
        self._writer: Any = None
        self._scene: Any = None
        if mcap:
            import foxglove
            from foxglove.mcap import MCAPWriteOptions

            _quiet_sdk_write_errors()
            self._context = foxglove.Context()  # this recording's own: several runs may share a process
            self._bus = BusChannels(self._context)
            self._file = _Watched(open(self.out / "recording.mcap", "wb"))
            self._writer = foxglove.open_mcap(self._file, context=self._context,
                                              writer_options=MCAPWriteOptions(chunk_size=CHUNK_BYTES))
            if metadata:
                self._writer.write_metadata("usvcosim", metadata)

    def row(self, text: str) -> None:
        """One row's text (contracts.timeseries.row_text), its newline added here."""
        self._csv.write(text + "\n")
        now = time.monotonic()
        if now - self._flushed >= FLUSH_S:
            self._csv.flush()
            self._flushed = now

    def message(self, key: str, message: Message, payload: bytes | None) -> None:
        """`payload`: the message's JSON as it crossed the bus (None in-process: encoded here)."""
        if self._writer is None:
            return
        if self._file is not None and self._file.error is not None:
            raise self._file.error
        self._bus.log(key, message, payload)

    def scene(self, update: SceneUpdate, sim_time_s: float) -> None:
        """The scene (services.scene) on /scene, stamped with its simulated time like every message."""
        if self._writer is None:
            return
        if self._scene is None:
            self._scene = SceneUpdateChannel(SCENE_TOPIC, context=self._context)
        self._scene.log(update, log_time=int(round(sim_time_s * 1e9)))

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
        watched, self._file = self._file, None
        try:
            if writer is not None:
                writer.close()
                self._bus.close()
                if self._scene is not None:
                    self._scene.close()
        finally:
            if watched is not None:
                watched.f.close()  # raises what its last flush met
                if watched.error is not None:
                    raise watched.error


def count_rows(path: str | Path) -> int:
    """How many whole rows the file holds (contracts.timeseries.whole_rows: the header and a last row
    cut short not counted)."""
    return len(whole_rows(Path(path).read_bytes())[1])
