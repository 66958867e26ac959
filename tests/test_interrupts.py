"""SIGTERM handled like Ctrl-C, only while a run is in progress, only in the main thread."""

import os
import signal
import threading

import pytest

from atrias_pin.interrupts import Terminated, install_sigterm_handler, sigterm_as_interrupt


@pytest.fixture
def custom_handler():
    calls = []

    def handler(signum, frame):
        calls.append(signum)

    previous = signal.signal(signal.SIGTERM, handler)
    yield handler, calls
    signal.signal(signal.SIGTERM, previous)


def test_sigterm_raises_terminated_inside_and_the_handler_is_restored(custom_handler):
    handler, calls = custom_handler
    with pytest.raises(Terminated) as info:
        with sigterm_as_interrupt():
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(1_000_000):  # the handler runs between bytecodes, at once
                pass
    assert isinstance(info.value, KeyboardInterrupt) and info.value.signum == signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) is handler
    os.kill(os.getpid(), signal.SIGTERM)  # the previous handler gets it again
    for _ in range(1000):
        if calls:
            break
    assert calls == [signal.SIGTERM]


def test_not_installed_outside_the_main_thread(custom_handler):
    handler, _ = custom_handler
    seen = []

    def worker():
        restore = install_sigterm_handler()
        seen.append(signal.getsignal(signal.SIGTERM))
        restore()

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert seen == [handler]


class _SigtermAt:
    """Stands like the standing controller, and sends SIGTERM to its own process at ``at`` s."""

    def __init__(self, at):
        from atrias_pin.control import StandingController

        self.inner, self.at, self.sent = StandingController(), at, False

    def reset(self, m):
        self.inner.reset(m)

    def step(self, m):
        if m.time >= self.at and not self.sent:
            self.sent = True
            os.kill(os.getpid(), signal.SIGTERM)
        return self.inner.step(m)

    def signals(self):
        return {}


def test_simulate_closes_a_terminated_run_and_restores_the_handler(robot, tmp_path, custom_handler):
    from atrias_pin.logs import read_run
    from atrias_pin.sim import simulate

    handler, calls = custom_handler
    res = simulate(robot, _SigtermAt(0.05), duration=2.0, out_dir=tmp_path / "run")
    assert res.status == "terminated" and "SIGTERM" in res.reason
    assert 0.05 <= res.sim_time < 0.1  # stopped right after the signal, not at the 2 s end
    run = read_run(tmp_path / "run")
    assert run.status == "terminated" and run.complete and len(run.log) >= 50
    assert signal.getsignal(signal.SIGTERM) is handler and calls == []
