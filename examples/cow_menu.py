"""The paper's three cows with a wand menu that changes the neighbour darkening (``cave.app``).

Wand button 1 steps to the next darkening level, button 2 to the previous one, and pushing the
joystick left or right (axis 0 past 0.5) does the same; the levels are ``options.levels``
(``"auto"`` is the paper's Table 2 for each cow's own diffuse reflectivity). The chosen level
travels in every FRAME, so every wall darkens the same from the same frame on; the menu is
drawn as a 2-D overlay on ``options.menu_wall``: one box per level, the chosen one lit, and a
bar as long as the darkening.

The master side keeps no GL and the walls keep no logic: the same class is loaded in every
process, and its master-side and wall-side halves never share memory.

Run it (the cow is not bundled: see examples/cow_menu.yaml):
``cave sim --config examples/cow_menu.yaml`` (keys 2 and 3 press wand buttons 1 and 2).
"""

from __future__ import annotations

from cave.app import HighlightViewer
from cave.model.highlight import table2_darkening

DEFAULT_LEVELS = ["auto", 0.0, 0.1, 0.2, 0.3, 0.5]


class CowMenu(HighlightViewer):
    payload_version = 1

    def __init__(self, options=None):
        super().__init__(options)
        raw = self.options.get("levels", DEFAULT_LEVELS)
        self.levels = [None if v == "auto" else float(v) for v in raw]
        if not self.levels or any(v is not None and not 0.0 <= v <= 1.0 for v in self.levels):
            raise ValueError(f"levels must be 'auto' or fractions in 0..1, got {raw!r}")
        self.menu_wall = str(self.options.get("menu_wall", "front"))
        self._pushed = False
        self._applied: object = "nothing yet"

    # ---------------------------------------------------------------- master
    def start(self, master):
        master.state.update(level=0, darkening=self.levels[0])

    def update(self, master, update):
        step = 0
        for e in update.events:
            if e.kind == "press" and e.button in (1, 2):
                step += 1 if e.button == 1 else -1
            elif e.kind == "axis" and e.axis == 0:
                if abs(e.value) >= 0.5 and not self._pushed:
                    step += 1 if e.value > 0 else -1
                    self._pushed = True
                elif abs(e.value) < 0.5:
                    self._pushed = False
        if step:
            level = (master.state["level"] + step) % len(self.levels)
            master.state.update(level=level, darkening=self.levels[level])
            master.send({"level": level})

    # ---------------------------------------------------------------- walls
    def frame(self, wall, frame):
        level = frame.state.get("level")
        if level is None or level == self._applied:
            return
        for o in wall.config.scene.objects:
            wall.set_darkening(o.name, frame.state.get("darkening"))  # None: walls.yaml's (Table 2)
        self._applied = level

    def overlay(self, wall, overlay):
        if wall.name != self.menu_wall:
            return
        chosen = wall.state.get("level", 0)
        box, gap, x0, y0 = 28, 6, 16, 16
        for k in range(len(self.levels)):
            lit = k == chosen
            overlay.rect(x0 + k * (box + gap), y0, box, box, (0.95, 0.8, 0.3, 0.95) if lit else (0.3, 0.3, 0.35, 0.8))
        dark = wall.state.get("darkening")
        if dark is None:  # auto: the first cow's Table 2 value, shown for scale
            objects = wall.config.scene.objects
            dark = table2_darkening(objects[0].material.diffuse) if objects else 0.0
        overlay.rect(x0, y0 + box + gap, 200 * float(dark), 6, (0.9, 0.9, 0.9, 0.9))
