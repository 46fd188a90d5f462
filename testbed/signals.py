"""Signals, from the first instruction of a command to the last.

:func:`install_interrupt_handlers` makes SIGINT, SIGTERM and SIGHUP raise
KeyboardInterrupt; inside :func:`interrupts_held` they are held instead, polled by
:func:`raise_if_interrupted` (a run's progress callback) and honoured when the outermost
block ends, so the final write of a run always completes. :func:`signal_received` says
whether one arrived at all, for the exit code of a command whose libraries turned the
KeyboardInterrupt into another error (an ImportError, Dask's AssertionError).

:func:`pause_point` is the tests' hook to signal an exact moment.
"""

from __future__ import annotations

import contextlib
import importlib.machinery
import os
import signal
import sys
import threading
import time

INTERRUPT_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)  # a closed terminal stops a command as Ctrl-C
_held = 0  # depth of interrupts_held blocks
_pending: int | None = None  # a signal that arrived while held
_received: int | None = None  # the last signal that arrived, held or not


REDELIVER_S = 0.05  # a signal that arrives where it is unsafe (below) is delivered again after this long


def _unsafe_to_interrupt(frame) -> bool:
    """Whether ``frame`` runs inside the initialisation of a compiled extension module (NumPy's,
    MuJoCo's: its loader is up the stack), or inside code ``exec``'d from a string (dataclasses and
    namedtuples make their methods so): a KeyboardInterrupt there breaks the module ("ImportError:
    initialization failed") or, passing through ``exec``, makes the interpreter exit by SIGINT
    whatever the command returns."""
    while frame is not None:
        if frame.f_code.co_filename == "<string>" or isinstance(frame.f_locals.get("self"),
                                                                 importlib.machinery.ExtensionFileLoader):
            return True
        frame = frame.f_back
    return False


def _on_signal(signum, frame) -> None:
    global _pending, _received
    _received = signum
    if _held:
        _pending = signum
        return
    if _unsafe_to_interrupt(frame):  # the signal comes again in a moment, where it is safe
        # To the main thread, so that a blocking call there (a sleep, a wait) is woken.
        threading.Timer(REDELIVER_S, signal.pthread_kill, (threading.main_thread().ident, signum)).start()
        return
    raise KeyboardInterrupt  # SIGTERM stops a command the way Ctrl-C does


def install_interrupt_handlers() -> dict:
    """SIGINT, SIGTERM and SIGHUP raise KeyboardInterrupt (held inside :func:`interrupts_held`);
    returns the previous handlers for :func:`restore_handlers`. Installed a second time (``python
    -m testbed`` installs them before importing the command line), a signal already received
    is kept."""
    global _held, _pending, _received
    if signal.getsignal(signal.SIGTERM) is not _on_signal:
        _held, _pending, _received = 0, None, None
    previous = {sig: signal.getsignal(sig) for sig in INTERRUPT_SIGNALS}
    for sig in INTERRUPT_SIGNALS:
        signal.signal(sig, _on_signal)
    return previous


def restore_handlers(previous: dict) -> None:
    global _pending
    for sig, handler in previous.items():
        signal.signal(sig, handler)
    _pending = None


def signal_received() -> bool:
    """Whether SIGINT, SIGTERM or SIGHUP arrived since :func:`install_interrupt_handlers`."""
    return _received is not None


def signal_expected() -> None:
    """Forget the signals received so far: they ended the command as it meant to end (the
    viewer runs until Ctrl-C)."""
    global _received
    _received = None


def hold_interrupts() -> None:
    """From now on hold every signal (the command is ending: its exit code says it was
    interrupted, and a second signal must not break the ending)."""
    global _held
    _held += 1


@contextlib.contextmanager
def interrupts_held():
    """Hold SIGINT/SIGTERM while the block runs; honour one (KeyboardInterrupt) when the
    outermost block ends normally. Work inside polls with :func:`raise_if_interrupted`."""
    global _held, _pending
    _held += 1
    try:
        yield
    finally:
        _held -= 1
    if not _held and _pending is not None:
        _pending = None
        raise KeyboardInterrupt


def raise_if_interrupted() -> None:
    """Raise KeyboardInterrupt if a held signal arrived (and forget it: it is being honoured)."""
    global _pending
    if _pending is not None:
        _pending = None
        raise KeyboardInterrupt


PAUSE_ENV = "TESTBED_PAUSE_AT"  # test hook: the name of a pause point to wait at
PAUSE_MAX_S = 60.0


def pause_point(name: str) -> None:
    """Test hook: with ``TESTBED_PAUSE_AT=name`` in the environment, say so on stderr and wait
    (at most a minute) until a signal arrives, so that a test signals this exact moment.
    Held signals stay held; an unheld one raises KeyboardInterrupt here."""
    if os.environ.get(PAUSE_ENV) != name:
        return
    print(f"testbed: paused at {name}", file=sys.stderr, flush=True)
    end = time.monotonic() + PAUSE_MAX_S
    while _pending is None and time.monotonic() < end:
        time.sleep(0.005)
