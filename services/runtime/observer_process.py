"""An in-process run's observer (the recorder, the live view) in a process of its own, as in a
distributed run, so its decoding, formatting and writing run on the other core while the run steps.

The run hands it every message it subscribes to, encoded once (the bytes the MCAP holds, the same
bytes a distributed run puts on the bus), in batches of BATCH over a socket pair; the observer
process decodes them, puts them through the observer's own step gate (services.runtime.gate, the
same rule as everywhere) and its `observe`, and steps the observer whenever the gate lets it. A full
socket holds the run back: the observer never falls more than a socket buffer's worth of messages
behind, and nothing is dropped. Each batch says how many steps the run has completed, and the observer writes
their rows (Core.confirm) as a lockstep tick would make it; at the end it writes exactly the rows
of the steps completed (RecorderCore.finish), closes its files and sends its report back.

Failures are the observer's: one that cannot start (its files), raises, dies, or takes in nothing for
the scenario's `barrier_timeout_s` (stalled: it is then killed) is reported as `RunFailed(instance,
reason)`, and the run stops with its name. The observer process runs in a
session of its own and ignores SIGINT and SIGTERM (the run decides when it ends and then waits for
its files); it ends by itself when the run's end of the stream closes.

Decoding the JSON gives back exactly the floats that were encoded (the distributed run relies on the
same), so timeseries.csv is byte-identical to an inline observer's.
"""

from __future__ import annotations

import pickle
import select
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from usvcosim.contracts import topics
from usvcosim.contracts.messages import CoreReport, Message, encode
from usvcosim.contracts.scenario import Scenario
from usvcosim.services.runtime.supervisor import RunFailed

BATCH = 256  # messages a send: ~28 steps of the default scenario, ~80 kB
START_TIMEOUT_S = 60.0  # a fresh interpreter, its imports, the observer's files
END_TIMEOUT_S = 30.0  # at least: a socket buffer's worth of messages, then closing the files
_HELD = (signal.SIGINT, signal.SIGTERM)


class _SignalHold:
    """SIGINT and SIGTERM (Ctrl-C, the runner's stop) held while a message to or from an observer is in
    flight, then raised as they came, so a stream is never cut mid-message by the run's own handlers.
    One handler for the main thread (where Python runs them) while any observer process is open: it
    notes a signal while held and hands it to the handler it replaced otherwise, so holding costs a
    counter, not a sigaction a message."""

    def __init__(self) -> None:
        self.users = 0
        self.depth = 0
        self.held: list[int] = []
        self.previous: dict[int, Any] = {}

    def install(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        if not self.users:
            self.previous = {sig: signal.signal(sig, self._handle) for sig in _HELD}
        self.users += 1

    def uninstall(self) -> None:
        if threading.current_thread() is not threading.main_thread() or not self.users:
            return
        self.users -= 1
        if not self.users:
            for sig, handler in self.previous.items():  # None: a handler not set from Python
                signal.signal(sig, signal.SIG_DFL if handler is None else handler)
            self.previous = {}

    def _handle(self, signum: int, frame: Any) -> None:
        if self.depth:
            self.held.append(signum)
        else:
            self._forward(signum, frame)

    def _forward(self, signum: int, frame: Any) -> None:
        handler = self.previous.get(signum, signal.SIG_DFL)
        if callable(handler):
            handler(signum, frame)
        elif handler == signal.SIG_DFL:
            signal.signal(signum, signal.SIG_DFL)
            signal.raise_signal(signum)

    @contextmanager
    def __call__(self) -> Iterator[None]:
        self.depth += 1
        try:
            yield
        finally:
            self.depth -= 1
            if not self.depth and self.held:
                held, self.held = dict.fromkeys(self.held), []
                for signum in held:
                    self._forward(signum, None)


_held_signals = _SignalHold()


def _reason(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def main() -> None:
    """`python -m usvcosim.services.runtime.observer_process FD INSTANCE`: the observer process, FD its end
    of the run's socket pair (a fresh interpreter: nothing of the run's script is imported again)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    conn = Connection(int(sys.argv[1]))
    try:
        instance, scenario, run_id, out_dir = conn.recv()
    except EOFError:
        return
    _serve(conn, instance, scenario, run_id, out_dir)


def _serve(conn: Connection, instance: str, scenario: Scenario, run_id: str, out_dir: str) -> None:
    """Build the core, then decode, gate, observe and step until the run ends."""
    from usvcosim.services.kinds import build_core, decode
    from usvcosim.services.runtime.faults import from_environment
    from usvcosim.services.runtime.gate import gate_for, gate_report

    try:
        faults = from_environment(instance)  # tests only (services.runtime.faults)
        faults.check_build()
        core = faults.wrap_core(build_core(instance, scenario, run_id, out_dir))
        gate = gate_for(core, scenario)
    except Exception as exc:
        conn.send(("failed", _reason(exc)))
        return
    conn.send(("ready", core.subscriptions()))
    failure: str | None = None
    completed: int | None = None
    topic_of: dict[str, str] = {}
    try:
        while True:
            try:
                message = conn.recv()  # ("batch" | "end", steps the run completed, [(key, payload)])
            except EOFError:  # the run went away: write what was computed
                break
            what, confirmed, batch = message
            for key, payload in batch:
                topic = topic_of.get(key)
                if topic is None:
                    topic = topic_of[key] = topics.parse(key).topic
                msg = decode(topic, payload)
                gate.put(key, msg)
                core.observe(key, msg, payload)
            k = gate.next_step
            while (inputs := gate.lockstep_inputs(k)) is not None:
                core.step(k, inputs)
                gate.stepped(k)
                k += 1
            if what == "end":
                completed = confirmed
                break
            if confirmed:
                core.confirm(confirmed - 1)
    except Exception as exc:
        failure = _reason(exc)
    try:
        core.finish(completed)
    except Exception as exc:
        failure = failure or _reason(exc)
    try:
        conn.send(("done", gate_report(gate).model_dump_json(), failure))
    except OSError:
        pass


class ObserverProcess:
    """The run's side: started at once (its interpreter starts while the run builds its other cores),
    `ready()` before the first step, `put` every message of its subscriptions, `finish(completed)` at
    the end. An observer that takes in nothing for `silent_s` (the scenario's barrier timeout) is
    stalled: RunFailed, and it is killed (what it had flushed stays readable)."""

    def __init__(self, instance: str, scenario: Scenario, run_id: str, out_dir: str | Path):
        self.instance = instance
        self.silent_s = scenario.simulation.barrier_timeout_s
        self._sock, theirs = socket.socketpair()
        with theirs:
            # a session of its own: the terminal's Ctrl-C is the run's to handle (it then ends the observer
            # by ending the stream), and never reaches an interpreter still importing
            try:
                self._proc = subprocess.Popen([sys.executable, "-m", __name__, str(theirs.fileno()), instance],
                                              pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL,
                                              start_new_session=True)
            except OSError:  # no process to be had (limits): the caller runs the observer inline
                self._sock.close()
                raise
        _held_signals.install()  # until _close
        self._batch: list[tuple[str, bytes]] = []
        self._report: CoreReport | None = None
        self._ended = False
        self._broken = False
        self.subscriptions: list[str] = []
        self.completed = 0  # the steps the run completed (set by the run): the observer may write them
        self._deliver((instance, scenario, run_id, str(out_dir)))

    def ready(self) -> None:
        """Wait until the observer is built (its files open); RunFailed if it cannot be. Its interpreter
        has been starting meanwhile, while the run built its other cores."""
        kind, *rest = self._receive(START_TIMEOUT_S, "to start")
        if kind != "ready":
            self._ended = True
            raise RunFailed(self.instance, rest[0] if rest else "did not start")
        self.subscriptions = rest[0]

    def put(self, key: str, msg: Message) -> None:
        self._batch.append((key, encode(msg)))
        if len(self._batch) >= BATCH:
            self._send()

    def _send(self) -> None:
        if self._readable(0.0):  # it has something to say before the end: it failed
            self._failed(self._last_word())
        try:
            with _held_signals():  # a batch out is a batch off the list
                self._deliver(("batch", self.completed, self._batch))
                self._batch = []
        except TimeoutError:
            self._stalled(f"took in nothing for {self.silent_s:g} s (stalled)")
        except OSError:  # it is gone
            self._failed(self._last_word())

    def _deliver(self, message: tuple[Any, ...]) -> None:
        """One message in multiprocessing.connection's framing (the observer reads it with a Connection),
        sent whole or not at all as far as the observer can tell: Ctrl-C and SIGTERM that arrive while it
        goes out are held (`_held_signals`) and raised once it is out. Should a send still be cut short
        (the observer stalled, or gone), the stream is closed at the end instead of ended (the observer
        then writes what it has)."""
        frame = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
        with _held_signals():
            try:
                self._sock.settimeout(self.silent_s)
                self._sock.sendall(struct.pack("!i", len(frame)) + frame)
            except BaseException:
                self._broken = True
                raise

    def _readable(self, timeout_s: float) -> bool:
        return bool(select.select([self._sock], [], [], timeout_s)[0])

    def _recv_exactly(self, n: int) -> bytes:
        self._sock.settimeout(None)
        data = b""
        while len(data) < n:
            chunk = self._sock.recv(n - len(data))
            if not chunk:
                raise EOFError
            data += chunk
        return data

    def _read(self) -> tuple[Any, ...]:
        """One whole message from the observer (Ctrl-C waits until it is read)."""
        with _held_signals():
            (n,) = struct.unpack("!i", self._recv_exactly(4))
            return pickle.loads(self._recv_exactly(n))

    def _last_word(self) -> Any:
        """What it said before it went, or None."""
        try:
            return self._read() if self._readable(0.0) else None
        except (OSError, EOFError):
            return None

    def _failed(self, said: Any) -> None:
        self._ended = True
        if said is None:
            raise RunFailed(self.instance, f"process exited with code {self._exit_code()}")
        self._report = CoreReport.model_validate_json(said[1])  # ("done", report, failure)
        raise RunFailed(self.instance, said[2] or "ended before the run did")

    def _stalled(self, reason: str) -> None:
        self._ended = True
        self._proc.kill()
        raise RunFailed(self.instance, reason)

    def _receive(self, timeout_s: float, what: str) -> tuple[Any, ...]:
        deadline = time.monotonic() + timeout_s
        while not self._readable(0.1):
            if self._proc.poll() is not None and not self._readable(0.0):
                raise RunFailed(self.instance, f"process exited with code {self._proc.returncode} (waiting {what})")
            if time.monotonic() > deadline:
                self._stalled(f"no answer within {timeout_s:g} s (waiting {what})")
        try:
            return self._read()
        except (OSError, EOFError):
            raise RunFailed(self.instance, f"process exited with code {self._exit_code()} (waiting {what})") from None

    def _exit_code(self) -> int | None:
        try:
            return self._proc.wait(5.0)
        except subprocess.TimeoutExpired:
            return None

    def finish(self, completed: int) -> None:
        """Hand over the last batch and the completed steps, wait for the files and the report; RunFailed
        naming the observer when it failed at any point."""
        if self._ended:
            self._close()
            return
        self._ended = True
        if self._broken:  # a message cut short: the observer sees the end of the stream instead
            self._close()
            return
        try:
            with _held_signals():
                self._deliver(("end", completed, self._batch))
                self._batch = []
        except TimeoutError:
            try:
                self._stalled(f"took in nothing for {self.silent_s:g} s (stalled)")
            finally:
                self._close()
        except OSError:
            pass  # it is gone: what it said, or its exit code, comes next
        try:
            # what is left in the socket (a buffer's worth), then closing its files
            said = self._receive(max(self.silent_s, END_TIMEOUT_S), "for its files")  # ("done", report, failure)
            self._report = CoreReport.model_validate_json(said[1])
            if said[2]:
                raise RunFailed(self.instance, said[2])
            if self._report.steps != completed:  # a run is complete only with every row
                raise RunFailed(self.instance, f"ended with {self._report.steps} of the {completed} steps")
        finally:
            self._close()

    def _close(self) -> None:
        if self._sock.fileno() != -1:
            _held_signals.uninstall()
        self._sock.close()  # it ends by itself on the closed stream
        try:
            self._proc.wait(10.0)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()

    def report(self) -> CoreReport | None:
        """What the observer reported at its end (None if it never did)."""
        return self._report


if __name__ == "__main__":
    main()
