"""One wall's drawing stack, assembled in one place: every program that draws a wall asks here.

A :class:`LocalWall` is what a wall process runs between FRAME and READY:

* a :class:`~wall_node.compute.WallComputer` (frusta, highlight classification, digest),
* a renderer (:class:`~wall_node.gl.GLRenderer` with its output, or the null renderer),
* the application's wall side (:class:`~wall_node.app_host.WallAppHost`), attached to the renderer,

sharing one list of scene items (an application may change one wall's darkening: it replaces
entries of that list, which the computer and the renderer both read).

Used by the wall process (:mod:`wall_node.main` through :class:`wall_node.node.WallNode`) and by
every tool that draws walls in its own process: ``cave render``, ``figures``, ``replay
--render``, ``view``, ``sim`` (:meth:`LocalWall.build`), and ``cave pattern``
(:func:`window_output`). The samples per pixel come from :mod:`wall_node.host`'s MSAA policy.
Sizes are (width, height) pixels.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cave.config import Config, Wall
from wall_node.app_host import WallAppHost
from wall_node.compute import SceneItem, WallFrame, load_scene
from wall_node.curved import wall_computer
from wall_node.host import choose_msaa, gl_renderer_name

if TYPE_CHECKING:
    import moderngl

    from cave.app import Application
    from cave.wire.protocol import Frame
    from wall_node.gl.outputs import Output
    from wall_node.renderer import Renderer


def too_large(ctx: moderngl.Context, walls: list[Wall], size: tuple[int, int] | None) -> str | None:
    """The first wall image (``size``, else each wall's resolution) this GL cannot render to, as
    one line naming the option or key that asks for it; None when every one fits."""
    from wall_node.gl.context import largest_image

    limit = largest_image(ctx)
    for wall in walls:
        w, h = size or wall.resolution
        if w > limit or h > limit:
            where = "--resolution" if size else f"walls.{wall.name}.resolution"
            return f"{where}: {w}x{h} is larger than this OpenGL renders ({limit}x{limit} at most)"
    return None


def one_eye_output(size: tuple[int, int], eye: str) -> Output:
    """An offscreen output that draws only ``eye`` (no second eye for nothing: ``cave sim``)."""
    from wall_node.gl.outputs import OffscreenOutput

    class OneEye(OffscreenOutput):
        def eyes_shown(self, eyes: tuple[str, ...], parity: int) -> tuple[str, ...]:
            return tuple(e for e in eyes if e == eye) or eyes[:1]

    return OneEye(size)


def window_output(wall: Wall, size: tuple[int, int] | None = None) -> Any:
    """The wall's own window (full screen, or ``wall.window``), with its GL context."""
    from wall_node.gl import WindowOutput

    return WindowOutput(wall, size)


def gl_renderer_class(wall: Wall) -> Any:
    """The GL renderer of a wall: planar (:class:`wall_node.gl.GLRenderer`), or curved
    (``walls[].surface``: :class:`wall_node.gl.curved.CurvedRenderer`, the same arguments)."""
    if wall.surface is not None:
        from wall_node.gl.curved import CurvedRenderer

        return CurvedRenderer
    from wall_node.gl import GLRenderer

    return GLRenderer


def wall_renderer(config: Config, wall: Wall, items: list[SceneItem], *, null: bool = False, window: bool = False,
                  window_at: tuple[int, int] | None = None, size: tuple[int, int] | None = None,
                  folder: str | Path | None = None, every: int = 1, msaa_option: str | None = None,
                  ctx: moderngl.Context | None = None) -> Renderer:  # fmt: skip
    """The wall process's renderer: null, or GL in a window or on an offscreen output.

    ``window_at``: a desktop window at (x, y) instead of full screen; ``folder``/``every``: PNG
    files of every ``every``-th presented frame (headless); ``msaa_option``: ``--msaa`` (None,
    ``auto`` or a number, :func:`wall_node.host.choose_msaa`); ``ctx``: the GL context of an
    offscreen output (default: a new headless EGL one). The renderer's ``msaa_why`` says why.
    """
    if null:
        from wall_node.renderer import NullRenderer

        return NullRenderer()
    GLRenderer = gl_renderer_class(wall)

    if window:
        if window_at:
            wall = replace(wall, window=(*window_at, *(size or wall.resolution)))
        out = window_output(wall, size)
        msaa, why = choose_msaa(msaa_option, config.render.msaa, gl_renderer_name(out.ctx))
        r: Renderer = GLRenderer(config, wall, items, output=out, msaa=msaa)
    else:
        from wall_node.gl import standalone_context
        from wall_node.gl.outputs import headless_output  # offscreen, PNG, or the wall's projector outputs

        output = headless_output(wall, size, folder, every)
        ctx = ctx or standalone_context()
        msaa, why = choose_msaa(msaa_option, config.render.msaa, gl_renderer_name(ctx))
        r = GLRenderer(config, wall, items, ctx=ctx, output=output, msaa=msaa)
    r.msaa_why = why  # type: ignore[attr-defined]  # read by describe_output
    return r


class LocalWall:
    """One wall's computer, renderer and application host over one list of scene items.

    ``items``: the list the renderer draws (the computer classifies the same list); default
    a freshly loaded scene. ``app_host``: the application's wall side (default: walls.yaml's
    application; ``with_app=False``: none, the built-in drawing only).
    """

    def __init__(self, config: Config, wall: Wall, renderer: Renderer, items: list[SceneItem] | None = None,
                 app_host: WallAppHost | None = None, with_app: bool = True):  # fmt: skip
        self.config, self.wall, self.renderer = config, wall, renderer
        self.items = items if items is not None else load_scene(config)
        self.computer = wall_computer(config, wall, self.items)  # one per facet on a curved wall
        self.app = app_host if app_host is not None or not with_app else WallAppHost(config, wall.name)
        attach = getattr(renderer, "attach_app", None)
        if attach is not None and self.app is not None:
            attach(self.app)

    @classmethod
    def build(cls, config: Config, wall: Wall, *, items: list[SceneItem] | None = None,
              ctx: moderngl.Context | None = None, size: tuple[int, int] | None = None, msaa: int | None = None,
              files: str | Path | None = None, every: int = 1, only_eye: str | None = None,
              app: Application | None = None, with_app: bool = True) -> LocalWall:  # fmt: skip
        """A wall drawn offscreen in this process (``ctx``: the GL context all such walls share).

        The output: ``files``: the wall's headless output writing PNGs there (every ``every``-th
        frame; projector outputs where the wall has them); ``only_eye``: offscreen, that eye
        alone; else offscreen at ``size`` (default the wall's resolution). ``items`` are copied
        into this wall's own list; ``msaa`` None is ``render.msaa`` (4 where unset). ``app``:
        the application instance whose wall side is attached (default: walls.yaml's).
        """
        GLRenderer = gl_renderer_class(wall)
        own = list(items) if items is not None else load_scene(config)
        output: Output | None = None
        if files is not None:
            from wall_node.gl.outputs import headless_output

            output, size = headless_output(wall, size, files, every), None
        elif only_eye is not None:
            output, size = one_eye_output(size or wall.resolution, only_eye), None
        renderer = GLRenderer(config, wall, own, ctx=ctx, size=size, msaa=msaa, output=output)
        host = WallAppHost(config, wall.name, app) if with_app else None
        return cls(config, wall, renderer, own, host, with_app)

    def compute(self, number: int, frame: Frame, defer: bool = False) -> WallFrame:
        """What the wall computes from a FRAME (``defer``: classify after each eye's main pass)."""
        return self.computer.compute(number, frame, defer=defer)

    def draw(self, number: int, frame: Frame, wf: WallFrame) -> None:
        """The application's state and events of the frame, then its eyes drawn."""
        if self.app is not None:
            self.app.receive(number, frame)
        self.renderer.render(wf)

    def skipped(self, number: int, frame: Frame) -> None:
        """A frame computed but not drawn: its events reach the application with the next drawn."""
        if self.app is not None:
            self.app.skipped(number, frame)

    def step(self, number: int, frame: Frame, draw: bool = True) -> WallFrame:
        """Compute (deferred classification) and, where ``draw``, draw one FRAME."""
        wf = self.compute(number, frame, defer=True)
        if draw:
            self.draw(number, frame, wf)
        else:
            self.skipped(number, frame)
        return wf

    def image(self, eye: str) -> Any:
        """The eye's last drawn RGB image (rows top to bottom; GL renderers only)."""
        return self.renderer.image(eye)  # type: ignore[attr-defined]

    def close(self) -> None:
        self.renderer.close()


def describe_output(renderer: Renderer, wall: Wall) -> str:
    """What the wall really shows: image size, stereo mode and output, and the GL renderer."""
    targets = getattr(renderer, "targets", None)
    if not targets:
        return f"{wall.stereo}, no GL (null renderer)"
    sizes = sorted({f"{w}x{h}" for w, h in (t.size for t in targets.values())})
    output = type(getattr(renderer, "output", None)).__name__
    where = {"WindowOutput": "window", "PngOutput": "offscreen, PNG files", "OffscreenOutput": "offscreen",
             "ProjectorOutputs": "offscreen projector outputs"}
    gl = gl_renderer_name(getattr(renderer, "ctx", None))
    msaa = getattr(renderer, "msaa", None)
    samples = f", msaa {msaa} ({getattr(renderer, 'msaa_why', 'render.msaa')})" if msaa is not None else ""
    return (f"{'/'.join(sizes)} per eye ({', '.join(targets)}), stereo {wall.stereo} "
            f"({where.get(output, output)}), GL renderer {gl}{samples}")  # fmt: skip


def run_header(renderer: Renderer, blas: dict[str, int]) -> dict[str, object]:
    """The first record of ``--presented``: how this wall renders (read by ``cave run``'s report)."""
    msaa = getattr(renderer, "msaa", None)
    return {"gl_renderer": gl_renderer_name(getattr(renderer, "ctx", None)) if msaa is not None else None,
            "msaa": msaa, "msaa_why": getattr(renderer, "msaa_why", None),
            "blas_threads": blas}  # fmt: skip
