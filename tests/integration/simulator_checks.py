"""Synthetic X input (XTest) for the simulator window tests, and a check run in its own process.

DISPLAY=:N python tests/integration/simulator_checks.py attached LOG_PATH
    a host glfw window with its own key callback; a SimulatorSource attached to it, driven by
    XTest key and button events; prints one JSON object (what the samples showed, whether the
    host's callback was still called and given back, whether closing finished the source).

Every wait is on a condition with a deadline that fails (no sleep stands in for an event).
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from tests.timing import scaled  # noqa: E402  (run as a script: the checkout onto the path first)

BUTTONS = {"left": 1, "middle": 2, "right": 3}


class WaitTimeoutError(AssertionError):
    """A condition did not come true before its deadline."""


def wait_for(what: str, condition: Callable[[], object], timeout: float = 20.0, step: Callable[[], None] | None = None):
    """Call ``step`` (default: a short pause) until ``condition()`` is truthy; its value, or WaitTimeoutError."""
    deadline = time.monotonic() + scaled(timeout)
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise WaitTimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
        if step is not None:
            step()
        else:
            time.sleep(0.02)  # a poll interval between checks of the condition


class XInput:
    """One X connection that finds a window by its title and sends it XTest keys and buttons."""

    def __init__(self, display: str | None = None):
        from Xlib import XK, X
        from Xlib import display as xdisplay
        from Xlib.ext import xtest

        self.X, self.XK, self.xtest = X, XK, xtest
        self.d = xdisplay.Display(display)
        if not self.d.has_extension("XTEST"):
            raise RuntimeError("the X server has no XTEST extension")
        self.root = self.d.screen().root

    def find(self, title: str):
        """The viewable top-level window titled ``title``, or None."""
        for w in self.root.query_tree().children:
            try:
                if w.get_wm_name() == title and w.get_attributes().map_state == self.X.IsViewable:
                    return w
            except Exception:  # a window that went away meanwhile
                continue
        return None

    def focus(self, window) -> None:
        """Keyboard focus on ``window`` and the pointer in its middle (buttons go there too)."""
        g = window.get_geometry()
        origin = window.translate_coords(self.root, 0, 0)  # the root's origin in the window
        x, y = -origin.x + g.width // 2, -origin.y + g.height // 2
        self.d.set_input_focus(window, self.X.RevertToParent, self.X.CurrentTime)
        self.xtest.fake_input(self.d, self.X.MotionNotify, x=x, y=y)
        self.d.sync()

    def key(self, name: str, down: bool) -> None:
        code = self.d.keysym_to_keycode(self.XK.string_to_keysym(name))
        if not code:
            raise RuntimeError(f"no keycode for {name!r}")
        self.xtest.fake_input(self.d, self.X.KeyPress if down else self.X.KeyRelease, code)
        self.d.sync()

    def button(self, name: str, down: bool) -> None:
        self.xtest.fake_input(self.d, self.X.ButtonPress if down else self.X.ButtonRelease, BUTTONS[name])
        self.d.sync()

    def close_window(self, window) -> None:
        """What a window manager's close button sends: WM_DELETE_WINDOW."""
        from Xlib.protocol import event

        protocols, delete = self.d.intern_atom("WM_PROTOCOLS"), self.d.intern_atom("WM_DELETE_WINDOW")
        window.send_event(event.ClientMessage(window=window, client_type=protocols,
                                              data=(32, [delete, self.X.CurrentTime, 0, 0, 0])), event_mask=0)  # fmt: skip
        self.d.sync()

    def close(self) -> None:
        self.d.close()


def attached(log_path: str) -> dict:
    import glfw

    from tracking.simulator import SimulatorSource

    if not glfw.init():
        return {"error": "no display"}
    glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
    glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
    glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
    glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
    window = glfw.create_window(200, 150, "host window", None, None)
    seen: list[tuple[int, int]] = []

    def host_key(win, key, scancode, action, mods):
        seen.append((key, action))

    glfw.set_key_callback(window, host_key)
    source = SimulatorSource(window=window, record=log_path)
    got: list = []

    def pump() -> None:
        got.extend(source.read(0.05))

    def last(sensor: str):
        return next((s for s in reversed(got) if s.sensor == sensor), None)

    x = XInput()
    try:
        xw = wait_for("the host window to be viewable", lambda: x.find("host window"), step=pump)
        x.focus(xw)
        wait_for("a first sample", lambda: last("head"), step=pump)
        z0 = last("head").pos[2]
        x.key("s", True)  # back: toward +z
        moved = wait_for("the head to move back", lambda: (h := last("head")) and h.pos[2] > z0 + 0.05 and h, step=pump)
        x.key("s", False)
        x.key("2", True)  # wand button 1
        wait_for("wand button 1", lambda: (w := last("wand")) and w.buttons == 2, step=pump)
        x.key("2", False)
        wait_for("wand button 1 released", lambda: (w := last("wand")) and w.buttons == 0, step=pump)
        x.key("Up", True)  # joystick forward
        wait_for("joystick axis 1 forward", lambda: (w := last("wand")) and w.axes == (0.0, 1.0), step=pump)
        x.key("Up", False)
        wait_for("the joystick centred", lambda: (w := last("wand")) and w.axes == (0.0, 0.0), step=pump)
        host_saw_s = (glfw.KEY_S, glfw.PRESS) in seen and (glfw.KEY_S, glfw.RELEASE) in seen
        glfw.set_window_should_close(window, True)
        after_close = source.read(0.05)
        finished = source.finished
        produced = source.count
        source.close()
        given_back = glfw.set_key_callback(window, None) is host_key
    finally:
        x.close()
    glfw.destroy_window(window)
    glfw.terminate()
    return {"error": None, "z0": z0, "moved_x": moved.pos[0], "moved_z": moved.pos[2], "host_saw_s": host_saw_s,
            "given_back": given_back, "after_close": len(after_close), "finished": finished,
            "produced": produced, "problems": list(source.problems)}  # fmt: skip


if __name__ == "__main__":
    checks = {"attached": attached}
    print(json.dumps(checks[sys.argv[1]](*sys.argv[2:])))
