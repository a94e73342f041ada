"""A one-line progress bar on stderr, with no dependency."""

from __future__ import annotations

import sys
import time


class Progress:
    """Draw ``[####....] done/total elapsed label`` on stderr, one redraw per step."""

    def __init__(self, total: int, enabled: bool = True, stream=None) -> None:
        self.total, self.done, self.enabled = total, 0, enabled and total > 0
        self.stream = sys.stderr if stream is None else stream
        self.start = time.perf_counter()

    def step(self, label: str = "") -> None:
        """Count one finished item and redraw."""
        self.done += 1
        if not self.enabled:
            return
        width = 30
        filled = int(width * self.done / self.total)
        elapsed = time.perf_counter() - self.start
        self.stream.write(
            f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} "
            f"{elapsed:6.1f}s {label[:40]:40s}"
        )
        if self.done == self.total:
            self.stream.write("\n")
        self.stream.flush()
