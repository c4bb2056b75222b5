"""botlab.nodes: the stop flag every node's loop polls."""

from __future__ import annotations

import os
import signal

import pytest

from botlab.nodes import stop_on_signals


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_sets_the_stop_flag(sig: signal.Signals) -> None:
    with stop_on_signals() as stop:
        assert not stop.is_set()
        os.kill(os.getpid(), sig)
        assert stop.wait(5.0)


def test_previous_handlers_come_back_even_after_an_error() -> None:
    before = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT)}
    with pytest.raises(RuntimeError), stop_on_signals():
        assert signal.getsignal(signal.SIGTERM) is not before[signal.SIGTERM]
        raise RuntimeError("node crashed")
    assert {sig: signal.getsignal(sig) for sig in before} == before
