"""What a run is doing: a bar over env steps that moves per epoch, and named phases (compiling a
program, evaluating) shown with their elapsed time while they last.

With the bar off, each finished phase is one line on stderr, so that a log still tells
compiling from training.
"""
from __future__ import annotations

import contextlib
import sys
import threading
import time

from tqdm import tqdm

DESC = "train"


class Progress:
    def __init__(self, total_steps: int, start_step: int = 0, show: bool = True, desc: str = DESC):
        self.show, self.desc = show, desc
        self.bar = tqdm(total=total_steps, initial=start_step, unit="step", unit_scale=True, disable=not show,
                        dynamic_ncols=True, desc=desc)
        self.phases: list[tuple[str, float]] = []  # (what, seconds)

    @contextlib.contextmanager
    def phase(self, what: str):
        """Show `what` and its elapsed seconds (refreshed every second) until the block ends."""
        t0, done = time.perf_counter(), threading.Event()

        def tick():
            while not done.wait(1.0):
                self.bar.set_description_str(f"{what}: {time.perf_counter() - t0:.0f} s")

        ticker = threading.Thread(target=tick, daemon=True)
        if self.show:
            self.bar.set_description_str(f"{what}: 0 s")
            ticker.start()
        try:
            yield
        finally:
            done.set()
            if self.show:
                ticker.join()
                self.bar.set_description_str(self.desc)
            seconds = time.perf_counter() - t0
            self.phases.append((what, seconds))
            line = f"{what}: {seconds:.1f} s"
            tqdm.write(line) if self.show else print(line, file=sys.stderr, flush=True)

    def advance(self, steps: int) -> None:
        self.bar.update(steps)

    def show_row(self, row: dict) -> None:
        post = {}
        if "training/sps" in row:
            post["sps"] = f"{row['training/sps']:.3g}"
        if "eval/episode_reward" in row:
            post["reward"] = f"{row['eval/episode_reward']:.1f}"
        if "eval/episode_landing_error_cm" in row:
            post["err_cm"] = f"{row['eval/episode_landing_error_cm']:.1f}"
        self.bar.set_postfix(post)

    def close(self) -> None:
        self.bar.close()
