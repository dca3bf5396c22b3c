"""Progress on stderr for long stages: done/total, rate and time left (tqdm), nothing when
quiet or when stderr is not a terminal and ``CATADIOPTRIC_PROGRESS`` is unset."""
from __future__ import annotations

import contextlib
import signal
import sys
import threading

from tqdm import tqdm


_interrupted = False


def _on_sigint(signum, frame):
    global _interrupted
    _interrupted = True
    raise KeyboardInterrupt


@contextlib.contextmanager
def interruptible():
    """SIGINT (Ctrl-C) raises KeyboardInterrupt as usual *and* is remembered, so that an
    interrupt which Dr.Jit swallows inside a kernel evaluation (it converts it to an error
    that can be lost) still stops the work at the next :meth:`Progress.update`, before any
    output is written. Main thread only; the previous handler is restored afterwards."""
    global _interrupted
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _interrupted = False
    previous = signal.signal(signal.SIGINT, _on_sigint)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class Progress:
    """``update(n)`` as work finishes; ``close()`` at the end (also as a context manager)."""

    def __init__(self, total: int, desc: str, *, unit: str = "step", quiet: bool = False):
        self.bar = tqdm(total=total, desc=desc, unit=unit, disable=quiet, file=sys.stderr,
                        dynamic_ncols=True, mininterval=1.0, bar_format="{desc}: {n_fmt}/{total_fmt} {unit}s "
                        "[{elapsed} elapsed, {remaining} left]")

    def update(self, n: int = 1) -> None:
        self.bar.update(n)
        if _interrupted:  # a Ctrl-C that the renderer swallowed: stop at this boundary
            raise KeyboardInterrupt

    def close(self) -> None:
        self.bar.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
