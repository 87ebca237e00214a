"""A scene you fly through: a course of metal gates in the world, written on ``cave.app`` only.

Fly with the wand's joystick (walls.yaml ``navigation: {mode: fly}``: push forward to fly where
the wand points); hold wand button 1 to grab the world, press button 3 to go back to the start.
Every gate you fly through turns gold on every wall in the same frame, and the front wall shows
the course's progress as a bar (the 2-D overlay).

It shows the API's parts:

* the master side keeps the logic: where the user's head is in the *world* (the inverse of the
  navigation applied to the head sample), which gates its path went through, and when; it sends
  a message for each gate passed;
* the state (``passed``) travels in every FRAME; every wall draws the gates itself, as its own
  meshes (``wall.mesh``), shaded with the emphasised highlight model (``eye.draw_mesh``), placed in
  the world (the navigation moves them), after the walls.yaml scene (``super().draw``);
* the paper's eye switch runs for every gate (``master.eye_switch``; ``draw_mesh(..., switch=)``):
  a gate that sweeps fast across the line of sight loses its highlight in one eye, alternating;
* the overlay is drawn on one wall only (``options.hud_wall``); its flash after a gate lasts
  0.4 s of the master's time (``frame.dt``, the same on every wall even when one skips frames)
  and its sparkles are drawn from the frame's seeded generator (``wall.rng``), so a replay or a
  second wall shows the same ones.

Run it: ``cave sim --config examples/flythrough.yaml`` (arrow up flies), ``cave run --config
examples/flythrough.yaml``, or on the cluster with that file on every host.
"""

from __future__ import annotations

import math

import numpy as np

from cave.app import HighlightViewer

METAL = {"diffuse": [0.6, 0.6, 0.65], "specular": [1.0, 1.0, 1.0], "shininess": 50}
GOLD = {"diffuse": [0.75, 0.55, 0.15], "specular": [1.0, 0.85, 0.5], "shininess": 30}


def course(count: int, spacing: float, start: float) -> list[tuple[float, float, float]]:
    """Gate centres in the world (m): a gentle slalom down the -z axis at eye height."""
    return [(0.6 * math.sin(0.9 * k), 1.25 + 0.2 * math.cos(0.7 * k), -(start + spacing * k)) for k in range(count)]


def gate_model(centre, radius: float) -> np.ndarray:
    """The ring (its axis is y) stood up to face the user (axis along z), scaled to ``radius`` m."""
    m = np.zeros((4, 4))
    m[0, 0] = radius
    m[1, 2] = -radius  # rotate +90 degrees about x: y -> z
    m[2, 1] = radius
    m[:3, 3] = centre
    m[3, 3] = 1.0
    return m


def crossed(a: np.ndarray, b: np.ndarray, centre: np.ndarray, radius: float) -> bool:
    """Whether the path a -> b (world, m) went through the gate: it crossed the gate's plane
    (z = centre z) within ``radius`` of its centre. A path, not a point, so a slow frame rate
    cannot fly through a gate unseen."""
    da, db = a[2] - centre[2], b[2] - centre[2]
    if da == db or da * db > 0:
        return False
    f = da / (da - db)
    at = a + f * (b - a)
    return bool(np.hypot(at[0] - centre[0], at[1] - centre[1]) < radius)


class Flythrough(HighlightViewer):
    payload_version = 1

    def __init__(self, options=None):
        super().__init__(options)
        o = self.options
        self.gates = course(int(o.get("gates", 12)), float(o.get("spacing", 2.5)), float(o.get("start", 2.0)))
        self.radius = float(o.get("radius", 0.5))  # m, the ring's size; flying within it passes the gate
        self.hud_wall = str(o.get("hud_wall", "front"))
        self._last: np.ndarray | None = None  # master: the head's previous world position

    # ---------------------------------------------------------------- master
    def start(self, master):
        master.state.update(passed=[], gates=len(self.gates), finished_at=None)

    def update(self, master, update):
        for k, centre in enumerate(self.gates):  # the paper's eye switch for each gate (flying past fast blinks it)
            master.eye_switch(f"gate{k}", centre)
        head = update.head
        if head is None:
            return
        world = (np.linalg.inv(master.navigation) @ np.array([*head.pos, 1.0]))[:3]  # the head in the world
        before, self._last = self._last, world
        if before is None:
            return
        passed = master.state["passed"]
        for k, centre in enumerate(self.gates):
            if k not in passed and crossed(before, world, np.asarray(centre), self.radius):
                passed.append(k)
                master.send({"gate": k, "t": update.t})
        if len(passed) == len(self.gates) and master.state["finished_at"] is None:
            master.state["finished_at"] = update.t

    # ---------------------------------------------------------------- walls
    def gl_setup(self, wall):
        self.metal = wall.mesh("builtin:ring", material=METAL, name="gate")
        self.gold = wall.mesh("builtin:ring", material=GOLD, name="gate passed")
        self.models = [gate_model(c, self.radius) for c in self.gates]
        self.flash = 0.0

    def frame(self, wall, frame):
        self.flash = max(0.0, self.flash - frame.dt)  # the master's dt: never the wall's own clock
        if any(e.kind == "message" and isinstance(e.data, dict) and "gate" in e.data for e in frame.events):
            self.flash = 0.4  # s the progress bar flashes after a gate

    def draw(self, wall, eye):
        super().draw(wall, eye)  # the walls.yaml scene
        passed = set(wall.state.get("passed", ()))
        for k, model in enumerate(self.models):
            eye.draw_mesh(self.gold if k in passed else self.metal, model, switch=f"gate{k}")  # world coordinates

    def overlay(self, wall, overlay):
        if wall.name != self.hud_wall:
            return
        w, _ = overlay.size
        done = len(wall.state.get("passed", ())) / max(1, len(self.gates))
        overlay.rect(20, 14, w - 40, 10, (0.2, 0.2, 0.25, 0.8))
        colour = (1.0, 1.0, 0.6, 1.0) if self.flash > 0 else (0.9, 0.7, 0.2, 0.9)
        overlay.rect(20, 14, (w - 40) * done, 10, colour)
        if self.flash > 0:  # sparkles along the bar: the frame's seeded draws, the same in both eyes
            for x, y in wall.rng(0).random((8, 2)):
                overlay.rect(20 + (w - 40) * done * x, 8 + 22 * y, 3, 3, (1.0, 1.0, 0.8, 1.0))
