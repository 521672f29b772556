"""The run's side of an observer process holds Ctrl-C and SIGTERM while a message is in flight
(services.runtime.observer_process._SignalHold): raised once the message is out, in the order they
came, through the handlers that were there before; those handlers are back afterwards."""

from __future__ import annotations

import signal

import pytest

from usvcosim.services.runtime.observer_process import _SignalHold


class Stop(Exception):
    pass


def _stop(signum, frame):
    raise Stop(signum)


def test_a_signal_during_a_held_block_is_raised_after_it_through_the_previous_handler():
    before_int, before_term = signal.getsignal(signal.SIGINT), signal.signal(signal.SIGTERM, _stop)
    hold = _SignalHold()
    hold.install()
    try:
        done = []
        with pytest.raises(KeyboardInterrupt):
            with hold():
                signal.raise_signal(signal.SIGINT)
                with hold():  # nested: released only by the outermost
                    signal.raise_signal(signal.SIGINT)
                done.append("the message went out whole")
        assert done == ["the message went out whole"]
        with pytest.raises(Stop):  # outside a held block: at once, by the previous handler
            signal.raise_signal(signal.SIGTERM)
            done.append("never")
        assert done == ["the message went out whole"]
    finally:
        hold.uninstall()
        signal.signal(signal.SIGTERM, before_term)
    assert signal.getsignal(signal.SIGINT) is before_int


def test_handlers_are_back_only_when_the_last_observer_process_closes():
    before = signal.getsignal(signal.SIGINT)
    hold = _SignalHold()
    hold.install()
    hold.install()
    hold.uninstall()
    assert signal.getsignal(signal.SIGINT) == hold._handle
    hold.uninstall()
    assert signal.getsignal(signal.SIGINT) is before
