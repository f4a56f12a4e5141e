"""What orbax and tensorstore report of a checkpoint read or write that fails, made one line.

orbax logs the failure (absl, with its traceback) before it raises; tensorstore's message runs to
pages and names the failing file, not the checkpoint; and the other reads or writes under way
when orbax gives up report again later, from other threads (`_late_report`). `train/checkpoint.py`
raises one line naming the checkpoint instead, and these reports are left out.
"""
from __future__ import annotations

import contextlib
import logging
import os
import pathlib
import re
import sys


def one_line(exc: BaseException) -> str:
    """`Type: first line of the message`, at most 300 characters (orbax's run to pages)."""
    lines = str(exc).strip().splitlines()
    text = f"{type(exc).__name__}: {lines[0] if lines else ''}"
    return text if len(text) <= 300 else text[:297] + "..."


@contextlib.contextmanager
def quiet():
    """orbax logs a failed read or write (with its traceback) before raising it; the caller
    reports it in one line instead."""
    log = logging.getLogger("absl")
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        log.setLevel(level)


def _late_report(unraisable=None, record: logging.LogRecord | None = None) -> bool:
    """A failed restore's (or write's) other reads and writes, still under way in tensorstore when
    orbax gives up, end after orbax has closed the event loop that awaited them: their callbacks
    then fail with "Event loop is closed" (reported as unraisable, a traceback each), and their
    tasks are logged as "exception was never retrieved" when collected, though nothing is left to
    do. Which of them come, and when, is a race."""
    if unraisable is not None:
        return unraisable.exc_type is RuntimeError and str(unraisable.exc_value) == "Event loop is closed"
    message = record.getMessage()
    return message.split("\n", 1)[0].endswith("exception was never retrieved") and (
        "tensorstore_spec" in message or "orbax" in message)


class _DropLateReports(logging.Filter):
    def filter(self, record):
        return not _late_report(record=record)


def drop_late_reports() -> None:
    """Leave out `_late_report`s (others as before) from the first failed restore or write on."""
    previous = sys.unraisablehook
    if getattr(previous, "drops_late_reports", False):
        return

    def hook(unraisable):
        if not _late_report(unraisable):
            previous(unraisable)
    hook.drops_late_reports = True
    sys.unraisablehook = hook
    logging.getLogger("asyncio").addFilter(_DropLateReports())


def write_error(exc: Exception, path: pathlib.Path) -> Exception:
    """An OSError naming `path` for a write that failed for lack of space (or another OS error:
    tensorstore reports it as a ValueError ending in [os_error_code='N']); else `exc`."""
    for e in (exc, exc.__cause__, exc.__context__):
        if isinstance(e, OSError) and e.errno:
            return OSError(e.errno, e.strerror, str(path))
    if code := re.search(r"os_error_code='(\d+)'", str(exc)):
        return OSError(int(code.group(1)), os.strerror(int(code.group(1))), str(path))
    return exc
