"""SIGTERM handled like Ctrl-C while a run (or a sweep) is in progress.

A job manager (systemd, Slurm, Kubernetes, ``kill``) asks a process to stop with SIGTERM, whose
default action kills the process at once. Inside :func:`sigterm_as_interrupt` a SIGTERM instead
raises :class:`Terminated`, a :class:`KeyboardInterrupt` subclass, in the main thread, so every
``except KeyboardInterrupt`` / ``finally`` cleanup path runs as for Ctrl-C, and callers that care
can tell the two apart (``isinstance(exc, Terminated)``): :func:`atrias_pin.sim.simulate` closes
the run with status ``terminated``; ``atrias run`` and ``atrias sweep`` exit with 143 (128 + 15).

The handler is installed only in the main thread (Python delivers signals there; elsewhere
``signal.signal`` is not allowed) and the previous handler is restored on exit. Standard library
only.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Callable, Iterator

__all__ = ["Terminated", "install_sigterm_handler", "sigterm_as_interrupt", "EXIT_SIGINT", "EXIT_SIGTERM"]

#: Exit codes of the command line after SIGINT (Ctrl-C) and SIGTERM: 128 + the signal number.
EXIT_SIGINT = 128 + int(signal.SIGINT)
EXIT_SIGTERM = 128 + int(signal.SIGTERM)


class Terminated(KeyboardInterrupt):
    """Raised in the main thread when SIGTERM arrives inside :func:`sigterm_as_interrupt`."""

    def __init__(self, signum: int = int(signal.SIGTERM)):
        super().__init__(f"terminated by {signal.Signals(signum).name}")
        self.signum = signum


def _raise_terminated(signum, frame):  # noqa: ARG001 - signal handler signature
    raise Terminated(signum)


def install_sigterm_handler() -> Callable[[], None]:
    """Make SIGTERM raise :class:`Terminated` from now on; returns the function that puts the
    previous handler back (call it once, e.g. in a ``finally``).

    Does nothing (and the returned function nothing either) outside the main thread, or when the
    current handler was installed outside Python and so could not be restored. Nested uses are
    fine: each restores the handler it found.
    """
    if threading.current_thread() is not threading.main_thread():
        return _nothing
    previous = signal.getsignal(signal.SIGTERM)
    if previous is None:  # set by C code: it could not be put back, so leave it alone
        return _nothing
    signal.signal(signal.SIGTERM, _raise_terminated)

    def restore() -> None:
        signal.signal(signal.SIGTERM, previous)

    return restore


def _nothing() -> None:
    return None


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Turn SIGTERM into :class:`Terminated` for the duration of the ``with`` block (see
    :func:`install_sigterm_handler`)."""
    restore = install_sigterm_handler()
    try:
        yield
    finally:
        restore()
