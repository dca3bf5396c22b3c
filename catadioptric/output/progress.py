"""Progress on stderr for long stages: done/total, rate and time left (tqdm), nothing when
quiet or when stderr is not a terminal and ``CATADIOPTRIC_PROGRESS`` is unset; interrupts
(Ctrl-C, SIGTERM) and what a job leaves for a rerun; the seconds each stage took."""
from __future__ import annotations

import contextlib
import signal
import sys
import threading
import time

from tqdm import tqdm


_interrupted = 0  # the signal number of the interrupt being handled, 0 when none
_saved = None  # what an interrupted job left on disk for a rerun (see resumable)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C's KeyboardInterrupt, so that every ``finally`` runs on the
    way out (temporary files removed, clusters stopped) instead of the process dying where
    it stands."""


def _on_signal(signum, frame):
    global _interrupted
    _interrupted = signum
    raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def interrupt_signal() -> int:
    """The number of the signal (SIGINT or SIGTERM) that interrupted the work, 0 if none."""
    return _interrupted


@contextlib.contextmanager
def interruptible():
    """SIGINT (Ctrl-C) and SIGTERM raise (KeyboardInterrupt, :class:`Terminated`) *and* are
    remembered, so that an interrupt which Dr.Jit swallows inside a kernel evaluation (it
    converts it to an error that can be lost) still stops the work at the next
    :meth:`Progress.update`, before any output is written. Main thread only; the previous
    handlers are restored afterwards."""
    global _interrupted, _saved
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _interrupted, _saved = 0, None
    previous = {sig: signal.signal(sig, _on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


@contextlib.contextmanager
def resumable(describe):
    """If the block is left by an exception (an interrupt above all), ``describe()`` — what
    is on disk for a rerun, e.g. ``"3 of 8 blocks saved in s.exr.parts"`` — is taken at that
    moment, for the interrupt's message (:func:`saved_for_resume`)."""
    global _saved
    try:
        yield
    except BaseException:
        try:
            _saved = describe()
        except Exception:  # never let the message hide the interrupt
            pass
        raise


def saved_for_resume() -> str | None:
    """What the job that was stopped left on disk for a rerun (None: nothing resumable)."""
    return _saved


class Progress:
    """``update(n)`` as work finishes; ``close()`` at the end (also as a context manager)."""

    def __init__(self, total: int, desc: str, *, unit: str = "step", quiet: bool = False):
        self.bar = tqdm(total=total, desc=desc, unit=unit, disable=quiet, file=sys.stderr,
                        dynamic_ncols=True, mininterval=1.0, bar_format="{desc}: {n_fmt}/{total_fmt} {unit}s "
                        "[{elapsed} elapsed, {remaining} left]")

    def update(self, n: int = 1) -> None:
        self.bar.update(n)
        if _interrupted:  # an interrupt that the renderer swallowed: stop at this boundary
            raise Terminated() if _interrupted == signal.SIGTERM else KeyboardInterrupt()

    def close(self) -> None:
        self.bar.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class Timings(dict):
    """Seconds per named stage."""

    @contextlib.contextmanager
    def stage(self, name):
        t0 = time.perf_counter()
        yield
        self[name] = round(self.get(name, 0.0) + time.perf_counter() - t0, 3)
