"""Commands beside the main one: reports of tracked runs (``ddtune-report``), the paper-layout tables,
the benchmark figures (``ddtune-bench``) and the prediction study (``ddtune-prediction-study``)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

#: Where the tools write a file given by a bare name (as the runs write theirs).
OUTPUTS = Path("outputs")


def output_path(path: Path | str) -> Path:
    """Where a tool writes ``path``: a bare file name goes into ``outputs/`` (a tool never litters
    the folder it is run in); a path with a folder, relative or absolute, is written as given. The
    folder is made."""
    path = Path(path)
    if path.parent == Path("."):
        path = OUTPUTS / path
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


class Progress:
    """One line per tenth of a long task on stderr: done/total, elapsed, and the time left."""

    def __init__(self, total: int, what: str) -> None:
        self.total, self.what, self.done = total, what, 0
        self.start = time.monotonic()
        self.next = max(1, total // 10)

    def step(self) -> None:
        self.done += 1
        if self.done >= self.next or self.done == self.total:
            self.next = self.done + max(1, self.total // 10)
            elapsed = time.monotonic() - self.start
            left = elapsed / self.done * (self.total - self.done)
            print(f"{self.what}: {self.done}/{self.total} done in {elapsed:.0f} s, about {left:.0f} s left",
                  file=sys.stderr, flush=True)
