"""How a process that draws like a wall tunes its host: MSAA samples, BLAS threads, the C heap.

Used by the wall process (``cave wall``), by the tools that draw walls in-process (``cave
replay --render``, ``render``, ``figures``, ``view``, ``sim``, ``pattern``: through
:mod:`wall_node.local`) and by ``cave run``, which chooses its walls' ``--msaa``.

The MSAA policy, in one place:

* ``render.msaa`` unset in walls.yaml (``None``) means "the wall's choice": :data:`DEFAULT_MSAA`
  samples, except where a wall is told ``--msaa auto``: ``cave run``'s walls and ``cave replay
  --render`` are (:func:`wall_msaa_option`), so on a software GL renderer
  (:data:`SOFTWARE_RENDERERS`, matched in ``GL_RENDERER``) they draw with :data:`SOFTWARE_MSAA`,
  where the multisampled resolve costs about half the frame;
* ``render.msaa`` set is used as given, on every renderer, unless a command line gives a number;
* :func:`choose_msaa` turns an option (None, ``auto`` or a number) into (samples, why).

The size of the flushed parts an eye's main pass is drawn in follows the renderer too
(:func:`draw_part_faces`: parts on a software rasteriser, one draw on a GPU).

Two more things a wall sets for itself at start, both logged: numpy's BLAS runs one thread
(:func:`pin_blas_threads`: OpenBLAS's worker threads busy-wait after each classification and take
the cores a software rasteriser draws with), and the heap a large mesh left behind goes back to
the system (:func:`release_free_heap`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import moderngl

#: ``GL_RENDERER`` names (lower case, any part) of software rasterisers
SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast", "software rasterizer")
#: MSAA samples of ``--msaa auto`` on a software renderer (llvmpipe on 2 cores: 40 fps against 19 at 4)
SOFTWARE_MSAA = 0
#: MSAA samples where walls.yaml leaves ``render.msaa`` unset and no ``--msaa auto`` applies
DEFAULT_MSAA = 4
MSAA_CHOICES = ("auto", "0", "1", "2", "4", "8", "16")


def gl_renderer_name(ctx: moderngl.Context | None) -> str:
    """``GL_RENDERER`` of a context, or ``unknown``."""
    try:
        return str(ctx.info["GL_RENDERER"]) if ctx is not None else "unknown"
    except Exception:  # noqa: BLE001 - a context that cannot say is still a context
        return "unknown"


def is_software(gl_renderer: str) -> bool:
    """Whether a ``GL_RENDERER`` string names a software rasteriser."""
    low = gl_renderer.lower()
    return any(name in low for name in SOFTWARE_RENDERERS)


#: faces per flushed part of a main pass on a software rasteriser (:func:`draw_part_faces`)
SOFTWARE_PART_FACES = 8192


def draw_part_faces(gl_renderer: str) -> int:
    """Faces per flushed part of an eye's main pass (:class:`wall_node.gl.eye.EyeRenderer`), for a
    ``GL_RENDERER``; 0 = one draw per object.

    On llvmpipe the drawing thread bins triangles while the worker threads rasterise what was
    flushed, so parts of :data:`SOFTWARE_PART_FACES` overlap the two (measured, eye.py). A GPU
    driver queues a draw and returns; parts would only add driver calls and flushes (123 per eye
    for a 1M-face mesh), so a hardware renderer draws each object at once.
    """
    return SOFTWARE_PART_FACES if is_software(gl_renderer) else 0


def configured_msaa(configured: int | None) -> int:
    """The samples ``render.msaa`` stands for: as set, else :data:`DEFAULT_MSAA`."""
    return DEFAULT_MSAA if configured is None else configured


def choose_msaa(option: str | None, configured: int | None, gl_renderer: str) -> tuple[int, str]:
    """(samples, why) for ``--msaa`` ``option`` (None, ``auto`` or a number) and ``render.msaa``
    (None where walls.yaml leaves it unset)."""
    samples = configured_msaa(configured)
    if option is None:
        return samples, "render.msaa"
    if option != "auto":
        return int(option), "--msaa"
    if is_software(gl_renderer):
        return SOFTWARE_MSAA, f"software renderer {gl_renderer.split(' (')[0]}; walls.yaml: {samples}"
    return samples, f"GPU {gl_renderer.split(' (')[0]}: render.msaa"


def wall_msaa_option(option: int | str | None, msaa_set: bool) -> str | None:
    """The ``--msaa`` of the walls ``cave run`` starts and of ``cave replay --render``: the
    command line's, else None where walls.yaml sets ``render.msaa`` (used as given), else ``auto``."""
    if option is not None:
        return str(option)
    return None if msaa_set else "auto"


def release_free_heap() -> bool:
    """Collect garbage cycles, then hand the C heap's free pages back to the system (glibc
    ``malloc_trim``); False where there is no such call (nothing is trimmed).

    Loading a large mesh leaves hundreds of MB behind: trimesh objects in reference cycles
    (freed only by the cycle collector) and freed pieces that glibc keeps. A 1M-face wall held
    850 MiB after loading where its arrays take 350 MiB (``benchmarks/bench_memory.py``).
    """
    import ctypes
    import ctypes.util
    import gc

    gc.collect()

    name = ctypes.util.find_library("c")
    try:
        trim = ctypes.CDLL(name).malloc_trim if name else None
    except (OSError, AttributeError):
        return False
    if trim is None:
        return False
    trim(0)
    return True


def pin_blas_threads(threads: int = 1) -> dict[str, int]:
    """Limit numpy's BLAS to ``threads``; return {library: threads now in use} as it reports.

    Empty when threadpoolctl is missing (then nothing is pinned; the wall logs it).
    """
    try:
        from threadpoolctl import threadpool_info, threadpool_limits
    except ImportError:
        return {}
    threadpool_limits(threads, user_api="blas")
    return {str(i.get("internal_api", "blas")): int(i["num_threads"]) for i in threadpool_info()
            if i.get("user_api") == "blas"}  # fmt: skip
