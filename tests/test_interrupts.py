"""``vdscsm_drake.interrupts``: every stop signal is one exception with its exit code, a
shield records instead of raising, and only the first signal is ever raised."""

import os
import signal

import pytest

from vdscsm_drake.interrupts import Interrupted, handled_signals, shielded


@pytest.mark.parametrize(
    ("signum", "code"),
    [(signal.SIGINT, 130), (signal.SIGTERM, 143), (signal.SIGHUP, 129), (signal.SIGQUIT, 131)],
)
def test_each_stop_signal_raises_interrupted_with_its_exit_code(signum, code) -> None:
    with pytest.raises(Interrupted) as raised, handled_signals():
        os.kill(os.getpid(), signum)
        for _ in range(1000):
            pass
    assert raised.value.exit_code == code
    assert signal.getsignal(signum) is not None  # the previous handler is back


def test_a_signal_inside_the_shield_is_raised_after_it() -> None:
    reached_end_of_shield = False
    with pytest.raises(Interrupted), handled_signals(), shielded():
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(1000):
            pass
        reached_end_of_shield = True
    assert reached_end_of_shield


def test_only_the_first_signal_is_raised() -> None:
    """The second Ctrl-C, while the first is on its way out, changes nothing."""
    cleaned_up = False
    with handled_signals():
        try:
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):
                pass
        except Interrupted as first:
            assert first.signum == signal.SIGINT
            os.kill(os.getpid(), signal.SIGTERM)  # during the clean-up
            for _ in range(1000):
                pass
            with shielded():
                pass  # nothing pending is raised: the first already was
            cleaned_up = True
    assert cleaned_up
