"""The tutorial's application (docs/app-tutorial.md): a metal ball that sits on the wand's tip
while button 1 is held and stays where it was let go; button 2 changes its colour.

The master decides (where the ball is, which colour), the state carries it, every wall draws it.
"""

from __future__ import annotations

import numpy as np

from cave.app import HighlightViewer
from cave.geometry.poses import tool_position

COLOURS = [[0.7, 0.7, 0.7], [0.75, 0.55, 0.15], [0.55, 0.2, 0.2]]


class WandBall(HighlightViewer):
    payload_version = 1
    state_schema = {"ball": list, "colour": int}  # the master refuses anything else, naming the key

    # master side: the logic
    def start(self, master):
        master.state.update(ball=[0.0, 1.2, -0.6], colour=0)

    def update(self, master, update):
        wand = update.wand
        if wand is not None and wand.buttons & 2:  # button 1 held: the ball rides on the tip
            tip = tool_position(wand.pos, wand.quat, master.config.tracking.wand_to_tip)
            world = np.linalg.inv(master.navigation) @ np.array([*tip, 1.0])
            master.state["ball"] = [round(float(v), 6) for v in world[:3]]
        if update.pressed(2):  # button 2: the next colour, and a message to every wall
            master.state["colour"] = (master.state["colour"] + 1) % len(COLOURS)
            master.send({"colour": master.state["colour"]})

    # wall side: the drawing
    def gl_setup(self, wall):
        self.balls = [wall.mesh("builtin:sphere", material={"diffuse": c, "specular": [1, 1, 1], "shininess": 60},
                                name=f"ball {k}") for k, c in enumerate(COLOURS)]  # fmt: skip

    def draw(self, wall, eye):
        super().draw(wall, eye)  # the walls.yaml scene first
        x, y, z = wall.state.get("ball", (0.0, 1.2, -0.6))
        model = np.diag([0.08, 0.08, 0.08, 1.0])
        model[:3, 3] = (x, y, z)
        eye.draw_mesh(self.balls[wall.state.get("colour", 0)], model)
