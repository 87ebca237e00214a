"""The wall's renderer interface, and the null renderer used to test the cluster.

A renderer draws a :class:`wall_node.compute.WallFrame` into its back buffer(s) with
:meth:`render` and shows it with :meth:`present` when SWAP arrives; :meth:`waiting` shows the
"waiting for the master" state. The GL renderer (``wall_node.gl``) implements the same calls.
"""

from __future__ import annotations

from typing import Protocol

from wall_node.compute import WallFrame


class Renderer(Protocol):
    def render(self, wf: WallFrame) -> None: ...

    def present(self, number: int) -> None: ...

    def waiting(self, text: str) -> None: ...

    def close(self) -> None: ...


class NullRenderer:
    """Draws nothing; remembers what it was asked to draw and present (cluster tests)."""

    def __init__(self):
        self.presented: list[int] = []
        self.rendered: list[int] = []
        self.waiting_text = ""

    def render(self, wf: WallFrame) -> None:
        self.rendered.append(wf.number)
        self.waiting_text = ""

    def present(self, number: int) -> None:
        self.presented.append(number)

    def waiting(self, text: str) -> None:
        self.waiting_text = text

    def close(self) -> None:
        pass
