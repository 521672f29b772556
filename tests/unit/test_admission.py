"""What a service takes from the bus (services.runtime.admission): its run's messages from each key's
owner, each once; a barrier resend's duplicates pass as not new; everything else is refused by reason."""

from __future__ import annotations

from usvcosim.contracts.messages import ClockTick, Header, StepDone
from usvcosim.services.runtime.admission import REPLAY_WINDOW, Admission

KEY = "usvcosim/r/plant.odin/_/done"


def done(seq: int, step: int = 0, run: str = "r", source: str = "plant@odin") -> StepDone:
    h = Header(run_id=run, source=source, seq=seq, step=step, sim_time_s=step * 0.1, sent_ns=0)
    return StepDone(header=h, service=source, compute_ns=0)


def tick(step: int) -> ClockTick:
    h = Header(run_id="r", source="clock", seq=step, step=step, sim_time_s=step * 0.1, sent_ns=0)
    return ClockTick(header=h, mode="lockstep", final_step=100, horizon=step)


def test_foreign_run_wrong_owner_and_replays_are_refused_and_counted():
    a = Admission("recorder", "r", owners={KEY: "plant@odin"})
    assert a.admit(KEY, done(0), None) is True
    assert a.admit(KEY, done(1, run="other"), None) is None
    assert a.admit(KEY, done(1, source="controller@odin"), None) is None
    assert a.admit(KEY, done(1, step=1), None) is True
    # seq 0 again, stamped long before the step in progress and no resend asked: a replay
    assert a.admit(KEY, done(0, step=0), tick(10)) is None
    assert a.refused == {"foreign_run": 1, "wrong_source": 1, "replayed": 1} and a.dropped == 3


def test_a_barrier_resend_s_duplicates_pass_as_not_new():
    a = Admission("recorder", "r")
    assert a.admit(KEY, done(5, step=9), tick(10)) is True
    assert a.admit(KEY, done(5, step=9), tick(10)) is False  # stamped for the step before: a resend
    assert a.admit(KEY, done(6, step=2), tick(10)) is True
    assert a.admit(KEY, done(6, step=2), tick(10)) is None
    a.resend_seen()
    assert a.admit(KEY, done(6, step=2), tick(10)) is False  # within the resend window
    assert a.dropped == 1


def test_the_replay_window_stays_bounded_and_refuses_what_is_older():
    a = Admission("recorder", "r")
    n = 2 * REPLAY_WINDOW + 1
    for seq in range(n):
        assert a.admit(KEY, done(seq, step=seq), None) is True
    assert len(a._seen[KEY]) <= 2 * REPLAY_WINDOW
    assert a.admit(KEY, done(3, step=3), tick(n)) is None  # older than the window kept
    assert a.admit(KEY, done(n, step=n), tick(n)) is True
