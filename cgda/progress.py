"""Progress on one line of standard error, for long work (teaching, the evolutionary search)."""

from __future__ import annotations

import math
import time
from typing import TextIO


class ProgressLine:
    """One line on a stream, rewritten at most ten times a second (and always for the final text)."""

    def __init__(self, enabled: bool, stream: TextIO):
        self.enabled, self.stream = enabled, stream
        self.last, self.width = -math.inf, 0
        self._open = False

    def show(self, text: str, final: bool = False) -> None:
        """Rewrite the line with ``text``; ``final`` ends it with a newline."""
        if not self.enabled:
            return
        now = time.monotonic()
        if final or now - self.last >= 0.1:
            # Padding rather than a terminal escape, so that a log file gets plain text.
            self.stream.write(f"\r{text.ljust(self.width)}" + ("\n" if final else ""))
            self.stream.flush()
            self.last, self.width, self._open = now, len(text), not final

    def end(self) -> None:
        """End a line left unfinished (by an interruption, say) so that what follows starts on its own."""
        if self._open:
            self.stream.write("\n")
            self.stream.flush()
            self._open = False
