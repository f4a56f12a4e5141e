"""SIGINT (Ctrl-C) and SIGTERM (a job scheduler) as a request to stop the run at a point it can
resume from without losing work.

While `StopRequests` is entered (in the main thread), the first of these signals only records
itself; the driver (train/run.py) looks at it between epochs, checkpoints where it is, and raises
`Stopped`, whose exit status is the shell's for that signal (128 + its number: 130, 143). A second
signal gets the handler there was before (Ctrl-C twice: KeyboardInterrupt at once), which is a
kill like any other: the checkpoints written until then stay.
"""
from __future__ import annotations

import signal
import threading

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Stopped(Exception):
    """The run stopped on `signum` at `step` env steps; `checkpoint`: the folder it continues from
    (None before the first one)."""

    def __init__(self, signum: int, step: int, checkpoint, out):
        self.signum, self.step, self.checkpoint, self.out = signum, step, checkpoint, out
        where = (f"checkpoint {checkpoint}" if checkpoint is not None else "no checkpoint yet")
        super().__init__(f"stopped by {signal.Signals(signum).name} at {step} env steps ({where}); "
                         f"`train --resume {out}` continues")

    @property
    def exit_status(self) -> int:
        return 128 + self.signum


class StopRequests:
    """Calling it is true once SIGINT or SIGTERM arrived (`signum` says which)."""

    def __init__(self):
        self.signum: int | None = None
        self._previous: dict = {}

    def __enter__(self) -> StopRequests:
        if threading.current_thread() is threading.main_thread():  # signal handlers live there only
            self._previous = {s: signal.signal(s, self._request) for s in SIGNALS}
        return self

    def _request(self, signum, frame) -> None:
        self.signum = signum
        self._restore()

    def _restore(self) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)  # None: one set outside Python
        self._previous = {}

    def __exit__(self, *exc) -> None:
        self._restore()

    def __call__(self) -> bool:
        return self.signum is not None
