"""A bounded list of one-line problem reports (skipped log lines, link errors) with a total.

Long-running sources meet bad input for days; keeping every report would grow without bound.
:class:`Problems` keeps the first ``keep`` lines in full, counts all of them in ``total``, and
optionally logs the first ``live`` as they happen (then one line saying the rest are counted).
It is a ``list`` of strings, so callers that only read lines need nothing special.
"""

from __future__ import annotations

import logging


class Problems(list[str]):
    """The first ``keep`` problem lines in full, and ``total`` of all (add with :meth:`add`)."""

    def __init__(self, keep: int = 100, logger: logging.Logger | None = None, live: int = 5, name: str = ""):
        super().__init__()
        self.keep, self.logger, self.live, self.name = keep, logger, live, name
        self.total = 0

    def add(self, line: str) -> None:
        """Record one problem (one line); logged at WARNING while ``total <= live``."""
        self.total += 1
        if len(self) < self.keep:
            self.append(line)
        if self.logger is not None:
            if self.total <= self.live:
                self.logger.warning("%s", line)
            elif self.total == self.live + 1:
                prefix = f"{self.name}: " if self.name else ""
                self.logger.warning("%smore problems; counting them, the summary comes at the end", prefix)

    @property
    def not_kept(self) -> int:
        """Problems counted but not kept in full."""
        return self.total - len(self)
