"""Outputs: where a wall's eye images go once the renderer has drawn them into targets.

The renderer always draws each eye into an offscreen target (``wall_node.gl.targets``); an
output says how big each target is and which eyes a frame needs, then presents them:

* :class:`OffscreenOutput`: keeps them for reading back (``cave render``, tests, benchmarks);
* :class:`PngOutput`: also writes every K-th presented frame as ``frame<N>_<eye>.png``;
* :class:`wall_node.gl.window.WindowOutput`: copies them into a window by the stereo table;
* later a warp output: the same images through a correction mesh.

Sizes are (width, height) in pixels; ``parity`` is the master's frame parity (0 or 1).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Protocol

import moderngl

from cave.errors import CaveError
from wall_node.gl.targets import OffscreenTarget


class OutputError(CaveError, ValueError):
    """An output asked for something it cannot hold (an empty image size)."""


class Output(Protocol):
    """What :class:`wall_node.gl.renderer.GLRenderer` asks of an output."""

    ctx: moderngl.Context | None  # a window brings its own context; None: any context will do

    def target_sizes(self, eyes: tuple[str, ...]) -> dict[str, tuple[int, int]]: ...

    def eyes_shown(self, eyes: tuple[str, ...], parity: int) -> tuple[str, ...]: ...

    def show(self, targets: Mapping[str, OffscreenTarget], parity: int) -> None: ...

    def present(self, number: int) -> None: ...

    def waiting(self, text: str) -> None: ...

    def close(self) -> None: ...


class OffscreenOutput:
    """Every eye at one size, every frame; the images stay in the targets for reading back."""

    ctx: moderngl.Context | None = None

    def __init__(self, size: tuple[int, int]):
        w, h = (int(v) for v in size)
        if w < 1 or h < 1:
            raise OutputError(f"image size must be at least 1x1 pixels, got {w}x{h}")
        self.size = (w, h)
        self.shown: Mapping[str, OffscreenTarget] = {}

    def target_sizes(self, eyes: tuple[str, ...]) -> dict[str, tuple[int, int]]:
        return {eye: self.size for eye in eyes}

    def eyes_shown(self, eyes: tuple[str, ...], parity: int) -> tuple[str, ...]:
        return eyes

    def show(self, targets: Mapping[str, OffscreenTarget], parity: int) -> None:
        self.shown = targets

    def present(self, number: int) -> None:
        pass

    def waiting(self, text: str) -> None:
        pass

    def close(self) -> None:
        self.shown = {}


class PngOutput(OffscreenOutput):
    """Writes the eyes of every ``every``-th presented frame to ``folder/frame<N>_<eye>.png``."""

    def __init__(self, folder: str | Path, size: tuple[int, int], every: int = 1):
        super().__init__(size)
        self.folder, self.every = Path(folder), max(1, every)

    def present(self, number: int) -> None:
        if self.shown and number % self.every == 0:
            self.write(number)

    def write(self, number: int) -> list[Path]:
        """Write the last shown eyes as frame ``number``; returns the paths written."""
        from PIL import Image

        self.folder.mkdir(parents=True, exist_ok=True)
        paths = []
        for eye, target in self.shown.items():
            path = self.folder / f"frame{number:06d}_{eye}.png"
            Image.fromarray(target.read()).save(path, compress_level=1)
            paths.append(path)
        return paths
