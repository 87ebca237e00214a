"""A curved wall's computer: one planar :class:`~wall_node.compute.WallComputer` per facet.

A curved wall (``walls[].surface``, :mod:`cave.geometry.curved`) is drawn through a few planar
facets; each facet is computed as a planar wall of its own would be (its off-axis frusta,
visibility, the highlight classified for its views), so the emphasis a curved wall shows is the
one classified for the views actually drawn. :class:`CurvedFrame` stands where a
:class:`~wall_node.compute.WallFrame` does for the wall process (READY's flags and entries).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

from cave.config import Config, Corners, Wall
from cave.geometry.curved import Facet, MeshSurface, ScreenMesh, facets, read_screen_mesh
from wall_node.compute import SceneItem, WallComputer, WallFrame

if TYPE_CHECKING:
    from cave.wire.protocol import Frame


def screen_mesh(wall: Wall) -> ScreenMesh | None:
    """The wall's screen mesh, read (None unless its surface is a mesh)."""
    return read_screen_mesh(wall.surface.path) if isinstance(wall.surface, MeshSurface) else None


def facet_wall(wall: Wall, f: Facet) -> Wall:
    """The planar wall of one facet (its corners and pixels, no outputs, no surface)."""
    corners = Corners(*(tuple(float(x) for x in p) for p in (f.pa, f.pb, f.pc)))  # type: ignore[arg-type]
    return replace(wall, name=f"{wall.name}.{f.name}", corners=corners, resolution=f.size, outputs=(), surface=None)


@dataclass
class CurvedFrame(WallFrame):
    """A curved wall's frame: one :class:`WallFrame` per facet, in the facets' order; ``eyes``
    are the first facet's (every facet has the same eye positions)."""

    facets: list[WallFrame] = field(default_factory=list)
    _entries: tuple[tuple[int, int, int], ...] | None = field(default=None, repr=False)

    @property
    def entries(self) -> tuple[tuple[int, int, int], ...]:
        """(object, eye code, digest) once per object and eye: the first facet that classified it."""
        if self._entries is None:
            seen: dict[tuple[int, int], int] = {}
            for wf in self.facets:
                for obj, eye, digest in wf.entries:
                    seen.setdefault((obj, eye), digest)
            self._entries = tuple((obj, eye, d) for (obj, eye), d in sorted(seen.items()))
        return self._entries

    @property
    def kept_frustum(self) -> bool:
        return any(wf.kept_frustum for wf in self.facets)


class CurvedComputer(WallComputer):
    """Computes a curved wall's facets (:func:`cave.geometry.curved.facets`) as planar walls."""

    def __init__(self, config: Config, wall: Wall, scene: list[SceneItem]):  # no super().__init__: no frustum of its own
        assert wall.surface is not None
        self.config, self.wall, self.scene = config, wall, scene
        self.mesh = screen_mesh(wall)
        self.facets = facets(wall.surface, wall.resolution, self.mesh)
        self.facet_walls = [facet_wall(wall, f) for f in self.facets]
        self.computers = [WallComputer(config, fw, scene) for fw in self.facet_walls]
        self.kept_frames = self.kept_episodes = 0
        self.undrawn, self.clipped = self.computers[0].undrawn, self.computers[0].clipped

    def compute(self, number: int, frame: Frame, defer: bool = False) -> CurvedFrame:
        parts = [c.compute(number, frame, defer=defer) for c in self.computers]
        self.kept_frames = max(c.kept_frames for c in self.computers)
        self.kept_episodes = max(c.kept_episodes for c in self.computers)
        return CurvedFrame(number, frame, parts[0].eyes, facets=parts)


def wall_computer(config: Config, wall: Wall, scene: list[SceneItem]) -> WallComputer:
    """The computer of a wall: planar, or one per facet of a curved wall."""
    return CurvedComputer(config, wall, scene) if wall.surface is not None else WallComputer(config, wall, scene)
