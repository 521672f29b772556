"""Which received messages a service takes: defence in depth behind the router's access control
(services.runtime.security). A message of another run, one that claims a sender other than its key's
owner, or one received before (a replay) is refused and counted by reason; the first few of each
reason are logged, then only counted. Transport only: no core, no Zenoh.
"""

from __future__ import annotations

import logging
import time

from usvcosim.contracts.messages import ClockTick, Message

log = logging.getLogger("usvcosim.service")

#: Sequence numbers kept per key against replays (a per-publisher counter: older ones are refused).
REPLAY_WINDOW = 4096
#: A barrier resend's duplicates arrive within milliseconds of its tick; they pass this long.
RESEND_WINDOW_S = 0.5
LOGGED_PER_REASON = 10


class Admission:
    def __init__(self, instance: str, run_id: str, owners: dict[str, str] | None = None):
        self.instance = instance
        self.run_id = run_id
        self.owners = owners or {}
        self.dropped = 0
        self.refused: dict[str, int] = {}  # reason -> messages refused
        self._seen: dict[str, set[int]] = {}  # key -> the newest sequence numbers received
        self._floor: dict[str, int] = {}  # key -> the oldest sequence number still in _seen after a purge
        self._resend_until = 0.0

    def resend_seen(self) -> None:
        """A barrier resend tick came: its duplicates are expected for a while."""
        self._resend_until = time.monotonic() + RESEND_WINDOW_S

    def refuse(self, reason: str, key: str, detail: str = "") -> None:
        self.dropped += 1
        self.refused[reason] = self.refused.get(reason, 0) + 1
        if self.refused[reason] <= LOGGED_PER_REASON:
            log.warning("%s: refused a message on %s (%s)%s", self.instance, key, reason,
                        f": {detail}" if detail else "")

    def admit(self, key: str, msg: Message, last_tick: ClockTick | None) -> bool | None:
        """None: refused (counted). False: a barrier resend's duplicate (it passes, but is not new): those
        within RESEND_WINDOW_S of a resend tick, or stamped for the step in progress or the one before
        (another service may resend before this one hears the tick). True: a new message."""
        h = msg.header
        if h.run_id != self.run_id:
            self.refuse("foreign_run", key, h.run_id)
            return None
        owner = self.owners.get(key)
        if owner is not None and h.source != owner:
            self.refuse("wrong_source", key, f"claims {h.source!r}, the key is {owner!r}'s")
            return None
        seen = self._seen.setdefault(key, set())
        if h.seq in seen:
            if (isinstance(msg, ClockTick) or time.monotonic() < self._resend_until
                    or (last_tick is not None and h.step >= last_tick.header.step - 1)):
                return False
            self.refuse("replayed", key, f"seq {h.seq} again")
            return None
        if seen and h.seq < self._floor.get(key, 0):  # older than the window kept: a replay of something old
            self.refuse("replayed", key, f"seq {h.seq} is older than the last {REPLAY_WINDOW} kept")
            return None
        seen.add(h.seq)
        if len(seen) > 2 * REPLAY_WINDOW:  # keep the newest REPLAY_WINDOW (memory stays flat over a long run)
            newest = sorted(seen)[-REPLAY_WINDOW:]
            self._seen[key] = set(newest)
            self._floor[key] = newest[0]
        return True
