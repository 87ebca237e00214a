"""The wall's renderer interface, and the null renderer used to test the cluster.

A renderer draws a :class:`wall_node.compute.WallFrame` into its back buffer(s) with
:meth:`render` and shows it with :meth:`present` when SWAP arrives; :meth:`waiting` shows the
"waiting for the master" state. The GL renderer (``wall_node.gl.GLRenderer``) implements the
same calls: it draws the eyes into offscreen targets and an output (PNG files, a window by
stereo layout) presents them.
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
    """Draws nothing; counts what it was asked to draw and present (cluster tests)."""

    def __init__(self):
        self.rendered = 0
        self.presented = 0
        self.waiting_text = ""

    def render(self, wf: WallFrame) -> None:
        self.rendered += 1
        self.waiting_text = ""

    def present(self, number: int) -> None:
        self.presented += 1

    def waiting(self, text: str) -> None:
        self.waiting_text = text

    def close(self) -> None:
        pass
