"""The wall's renderer interface, and the null renderer used to test the cluster.

A renderer draws a :class:`wall_node.compute.WallFrame` into its back buffer(s) with
:meth:`render` and shows it with :meth:`present` when SWAP arrives; :meth:`waiting` shows the
"waiting for the master" state. The GL renderer (``wall_node.gl``) implements the same calls.
"""

from __future__ import annotations

import json
import time
from typing import Protocol

from wall_node.compute import WallFrame


class Renderer(Protocol):
    def render(self, wf: WallFrame) -> None: ...

    def present(self, number: int) -> None: ...

    def waiting(self, text: str) -> None: ...

    def close(self) -> None: ...


class NullRenderer:
    """Draws nothing; remembers (and optionally logs) what it was asked to present."""

    def __init__(self, log_path: str | None = None, clock=time.monotonic):
        self.presented: list[int] = []
        self.rendered: list[int] = []
        self.waiting_text = ""
        self._rendered_t = 0.0
        self._latency = 0.0
        self.clock = clock
        self._log = open(log_path, "w", encoding="utf-8") if log_path else None  # noqa: SIM115

    def render(self, wf: WallFrame) -> None:
        self.rendered.append(wf.number)
        self._rendered_t = self.clock()
        self._latency = wf.received_t - wf.sent_t
        self.waiting_text = ""

    def present(self, number: int) -> None:
        self.presented.append(number)
        if self._log:
            self._log.write(
                json.dumps(
                    {
                        "frame": number,
                        "t": self.clock(),
                        "rendered_t": self._rendered_t,
                        "frame_latency_s": self._latency,
                    }
                )
                + "\n"
            )
            self._log.flush()

    def waiting(self, text: str) -> None:
        if text != self.waiting_text and self._log:
            self._log.write(json.dumps({"waiting": text, "t": self.clock()}) + "\n")
            self._log.flush()
        self.waiting_text = text

    def close(self) -> None:
        if self._log:
            self._log.close()
