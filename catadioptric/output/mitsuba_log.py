"""Mitsuba's warnings collected during a stage and reported once each (with a count), instead
of once per pattern."""
from __future__ import annotations

import collections
import contextlib
import re
import sys


@contextlib.contextmanager
def collected_warnings(*, quiet: bool = False):
    """Route Mitsuba's log through a collector while the block runs; afterwards print each
    distinct warning once (``quiet``: not at all). Errors still raise as usual."""
    from catadioptric.simulator.runtime import mi
    logger = mi.logger() if hasattr(mi, "logger") else mi.Thread.thread().logger()
    counts: collections.Counter = collections.Counter()

    class Collector(mi.Appender):
        def append(self, level, text):
            if level >= mi.LogLevel.Warn:
                # strip the timestamp and colour codes Mitsuba's formatter adds
                msg = re.sub(r"\x1b\[[0-9;]*m", "", str(text)).strip()
                msg = re.sub(r"^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d\s+", "", msg)
                counts[msg] += 1

        def log_progress(self, progress, name, formatted, eta, ptr=None):
            pass

    saved = [logger.appender(i) for i in range(logger.appender_count())]
    collector = Collector()
    logger.clear_appenders()
    logger.add_appender(collector)
    try:
        yield counts
    finally:
        logger.clear_appenders()
        for a in saved:
            logger.add_appender(a)
        if not quiet:
            for msg, n in counts.items():
                print(f"mitsuba: {msg}" + (f" (×{n})" if n > 1 else ""), file=sys.stderr)
