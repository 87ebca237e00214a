"""Hardware swap lock: ``GLX_NV_swap_group`` (swap groups, swap barriers, the frame counter).

On NVIDIA professional GPUs linked by Quadro Sync boards, a window that joins a *swap group*
swaps only together with the other windows of that group, and a group bound to a *swap
barrier* swaps only together with the groups of the other nodes bound to it: the walls then
change image at the same refresh, in hardware. The frame-lock hardware also keeps a *frame
counter* shared by every locked node.

:func:`for_current_window` is called once, on the thread that swaps, with the wall window's
context current (GLX calls act on the calling thread's current context and drawable): it
checks the extension in ``glXQueryExtensionsString``, looks up ``glXJoinSwapGroupNV``,
``glXBindSwapBarrierNV``, ``glXQueryMaxSwapGroupsNV`` and ``glXQueryFrameCountNV`` with
``glXGetProcAddress`` (ctypes on ``libGL.so.1``), joins ``cluster.swap_group`` and binds it to
``cluster.swap_barrier``, in that order. Whatever is missing or refused, the wall falls back to
the software barrier (the master's SWAP) and says so in one log line; it never fails to start
for it. :class:`SwapLock` reports the outcome (``stats()``: ``swap_lock`` ``hardware`` or
``software``, ``frame_counter``) and gives frame-sequential walls their eye parity from the
hardware counter where one exists (``parity``).

The calls go through a small :class:`GLX` protocol, so tests drive the available path with a
fake binding. Group and barrier numbers are the extension's (1..max; 0 = none).
"""

from __future__ import annotations

import ctypes
import logging
import threading
from dataclasses import dataclass, field
from typing import Protocol

from cave.errors import CaveError

log = logging.getLogger("cave.wall")
EXTENSION = "GLX_NV_swap_group"
HARDWARE, SOFTWARE = "hardware", "software"
FUNCTIONS = ("glXJoinSwapGroupNV", "glXBindSwapBarrierNV", "glXQueryMaxSwapGroupsNV", "glXQueryFrameCountNV")


class SwapLockError(CaveError, RuntimeError):
    """The swap lock was used from a thread other than the one that swaps."""


class GLX(Protocol):
    """The GLX calls the swap lock makes, for the calling thread's current context and window."""

    def extensions(self) -> str: ...

    def max_swap_groups(self) -> tuple[int, int] | None: ...  # (groups, barriers); None: refused

    def join_swap_group(self, group: int) -> bool: ...

    def bind_swap_barrier(self, group: int, barrier: int) -> bool: ...

    def frame_count(self) -> int | None: ...  # None: no frame counter (no frame lock)


class CtypesGLX:
    """:class:`GLX` through ctypes on ``libGL.so.1`` for the current context (X11 only).

    Raises :class:`OSError` when libGL or the current GLX display is missing (e.g. an EGL or
    Wayland window); :func:`for_current_window` reports that as "no swap lock here".
    """

    def __init__(self, lib: str = "libGL.so.1", x11: str = "libX11.so.6"):
        gl = ctypes.CDLL(lib)
        gl.glXGetCurrentDisplay.restype = ctypes.c_void_p
        gl.glXGetCurrentDrawable.restype = ctypes.c_ulong
        gl.glXQueryExtensionsString.restype = ctypes.c_char_p
        gl.glXQueryExtensionsString.argtypes = [ctypes.c_void_p, ctypes.c_int]
        gl.glXGetProcAddress.restype = ctypes.c_void_p
        gl.glXGetProcAddress.argtypes = [ctypes.c_char_p]
        self.display = gl.glXGetCurrentDisplay()
        self.drawable = gl.glXGetCurrentDrawable()
        if not self.display or not self.drawable:
            raise OSError("no current GLX context on this thread (not an X11/GLX window)")
        xlib = ctypes.CDLL(x11)
        xlib.XDefaultScreen.restype = ctypes.c_int
        xlib.XDefaultScreen.argtypes = [ctypes.c_void_p]
        self.screen = int(xlib.XDefaultScreen(self.display))
        self.gl = gl
        self._fn: dict[str, object] = {}

    def extensions(self) -> str:
        raw = self.gl.glXQueryExtensionsString(self.display, self.screen)
        return raw.decode("ascii", "replace") if raw else ""

    def _proc(self, name: str, *argtypes):
        if name not in self._fn:
            address = self.gl.glXGetProcAddress(name.encode("ascii"))
            self._fn[name] = ctypes.CFUNCTYPE(ctypes.c_int, *argtypes)(address) if address else None
        return self._fn[name]

    def max_swap_groups(self) -> tuple[int, int] | None:
        f = self._proc("glXQueryMaxSwapGroupsNV", ctypes.c_void_p, ctypes.c_int,
                       ctypes.POINTER(ctypes.c_uint), ctypes.POINTER(ctypes.c_uint))  # fmt: skip
        groups, barriers = ctypes.c_uint(0), ctypes.c_uint(0)
        if f is None or not f(self.display, self.screen, ctypes.byref(groups), ctypes.byref(barriers)):
            return None
        return int(groups.value), int(barriers.value)

    def join_swap_group(self, group: int) -> bool:
        f = self._proc("glXJoinSwapGroupNV", ctypes.c_void_p, ctypes.c_ulong, ctypes.c_uint)
        return bool(f is not None and f(self.display, self.drawable, group))

    def bind_swap_barrier(self, group: int, barrier: int) -> bool:
        f = self._proc("glXBindSwapBarrierNV", ctypes.c_void_p, ctypes.c_uint, ctypes.c_uint)
        return bool(f is not None and f(self.display, group, barrier))

    def frame_count(self) -> int | None:
        f = self._proc("glXQueryFrameCountNV", ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(ctypes.c_uint))
        count = ctypes.c_uint(0)
        if f is None or not f(self.display, self.screen, ctypes.byref(count)):
            return None
        return int(count.value)


@dataclass
class SwapLock:
    """What the wall's swaps are locked by, and the hardware frame counter where one exists."""

    wall: str
    state: str = SOFTWARE  # HARDWARE or SOFTWARE
    group: int = 0
    barrier: int = 0
    reason: str = ""  # why the lock is software (empty when hardware)
    glx: GLX | None = None
    thread: int = field(default_factory=threading.get_ident)  # the swapping thread
    counter: bool = False  # whether the hardware frame counter answers

    @property
    def hardware(self) -> bool:
        return self.state == HARDWARE

    def _here(self) -> None:
        if threading.get_ident() != self.thread:
            raise SwapLockError(f"wall {self.wall}: the swap lock is used only on the thread that swaps")

    def frame_count(self) -> int | None:
        """The hardware frame counter now, or None (software lock, or no frame lock)."""
        if not (self.hardware and self.counter and self.glx is not None):
            return None
        self._here()
        return self.glx.frame_count()

    def parity(self, master_parity: int) -> int:
        """The eye parity (0 left, 1 right) of the swap about to happen.

        From the hardware counter where it exists: the frame the next swap lands on,
        ``(count + 1) % 2``, the same on every frame-locked node whatever each one received;
        otherwise the master's parity from the FRAME.
        """
        count = self.frame_count()
        return master_parity if count is None else (count + 1) % 2

    def stats(self) -> dict:
        """``swap_lock`` (``hardware``/``software``) and ``frame_counter`` (None without one)."""
        return {"swap_lock": self.state, "frame_counter": self.frame_count()}

    def describe(self) -> str:
        if self.hardware:
            counter = self.frame_count()
            where = f", frame counter {counter}" if counter is not None else ", no frame counter (no frame lock)"
            barrier = f", barrier {self.barrier}" if self.barrier else " (no barrier: this node's windows only)"
            return f"hardware swap lock active: {EXTENSION} group {self.group}{barrier}{where}"
        return f"software swap lock (the master's SWAP barrier): {self.reason}"

    def leave(self) -> None:
        """Leave the swap group (group 0) before the window goes; on the swapping thread."""
        if self.hardware and self.glx is not None:
            self._here()
            self.glx.join_swap_group(0)
            self.state, self.reason = SOFTWARE, "left the swap group"


def join(glx: GLX | None, wall: str, group: int, barrier: int, unavailable: str = "") -> SwapLock:
    """Join ``group`` and bind ``barrier`` through ``glx`` (on this, the swapping, thread).

    ``glx`` None means no GLX here (``unavailable`` says why). Any step that is missing or
    refused leaves the software barrier in charge; the outcome is logged once.
    """
    lock = SwapLock(wall, group=group, barrier=barrier, glx=glx)

    def software(reason: str) -> SwapLock:
        lock.state, lock.reason = SOFTWARE, reason
        log.info("wall %s: %s", wall, lock.describe())
        return lock

    if barrier and not group:
        return software(f"cluster.swap_barrier {barrier} needs a cluster.swap_group; neither is used")
    if glx is None:
        return software(f"no GLX here ({unavailable or 'not an X11 window'}); {EXTENSION} not tried")
    offered = EXTENSION in glx.extensions().split()
    if group == 0:
        hint = f"; the display offers {EXTENSION}: set cluster.swap_group to use it" if offered else ""
        return software(f"cluster.swap_group is 0{hint}")
    if not offered:
        return software(f"the display does not offer {EXTENSION} (it needs an NVIDIA professional GPU and driver)")
    limits = glx.max_swap_groups()
    if limits is None:
        return software("glXQueryMaxSwapGroupsNV refused")
    if group > limits[0] or barrier > limits[1]:
        return software(f"cluster.swap_group {group} / swap_barrier {barrier} exceed what the driver offers "
                        f"(groups 1..{limits[0]}, barriers 1..{limits[1]})")  # fmt: skip
    if not glx.join_swap_group(group):
        return software(f"glXJoinSwapGroupNV refused group {group}")
    if barrier and not glx.bind_swap_barrier(group, barrier):
        glx.join_swap_group(0)
        return software(f"glXBindSwapBarrierNV refused barrier {barrier} for group {group} (is Quadro Sync "
                        "frame lock enabled in nvidia-settings?); left the group")  # fmt: skip
    lock.state = HARDWARE
    lock.counter = glx.frame_count() is not None
    log.info("wall %s: %s", wall, lock.describe())
    return lock


def for_current_window(wall: str, group: int, barrier: int) -> SwapLock:
    """The swap lock of the window whose GLX context is current on this thread."""
    try:
        glx: GLX | None = CtypesGLX()
        why = ""
    except (OSError, AttributeError) as exc:  # no libGL, no GLX symbols, no current GLX context
        glx, why = None, str(exc)
    return join(glx, wall, group, barrier, why)


def attach(output: object, wall: str, group: int, barrier: int) -> SwapLock:
    """The swap lock of a renderer's output, made on this (the swapping) thread.

    An output with a glfw window (``output.glfw``, ``output.window``) has its context made
    current and joins; any other output (offscreen, PNG files) swaps nothing: a software lock,
    not logged.
    """
    glfw, window = getattr(output, "glfw", None), getattr(output, "window", None)
    if glfw is None or window is None:
        return SwapLock(wall, reason="offscreen output: no window swaps")
    glfw.make_context_current(window)
    return for_current_window(wall, group, barrier)
