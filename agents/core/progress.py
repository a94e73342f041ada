"""Progress bars: tqdm (``tqdm.auto``, so notebooks get their widget), one per long loop.

A bar appears only once its loop has run for ``delay`` seconds (short work stays quiet)
and shows the count, the rate and tqdm's time estimate; ``enabled=False`` turns it off.
"""

from __future__ import annotations

import sys
from contextlib import contextmanager

from tqdm.auto import tqdm

_QUIET = [0]  # how many quiet() blocks are open: no bar inside them


@contextmanager
def quiet():
    """No progress bar inside this block (a harness running many fits shows its own)."""
    _QUIET[0] += 1
    try:
        yield
    finally:
        _QUIET[0] -= 1


class Progress:
    """A tqdm bar over ``total`` items: :meth:`step` counts one and shows its label."""

    def __init__(
        self, total: int, enabled: bool = True, stream=None, desc: str = "", delay: float = 2.0
    ) -> None:
        self.total, self.done = total, 0
        self.enabled = bool(enabled) and total > 0 and not _QUIET[0]
        self.bar = tqdm(
            total=total,
            desc=desc or None,
            disable=not self.enabled,
            file=sys.stderr if stream is None else stream,
            delay=delay,
            dynamic_ncols=True,
            leave=True,
        )

    def step(self, label: str = "") -> None:
        """Count one finished item; show ``label`` beside the bar."""
        self.done += 1
        if self.enabled:
            self.bar.set_postfix_str(label[:60], refresh=False)
        self.bar.update(1)
        if self.done == self.total:
            self.close()

    def running(self, label: str) -> None:
        """Name the item that starts now (a bar names what runs, not what finished)."""
        if self.enabled:
            self.bar.set_postfix_str(f"running {label}"[:60], refresh=True)

    def advance(self, n: int) -> None:
        """Count ``n`` items at once (a loop too hot for a call per item)."""
        self.done += n
        self.bar.update(n)

    def close(self) -> None:
        """End the bar (also when the loop stops early)."""
        self.bar.close()
