"""Swap-lock checks in their own process (GLX, never beside EGL): prints one JSON object.

DISPLAY=:N python tests/integration/swapgroup_checks.py window GROUP BARRIER
"""

from __future__ import annotations

import json
import logging
import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from cave.geometry.meshes import sphere  # noqa: E402
from tests.integration import glscene as gs  # noqa: E402


class Lines(logging.Handler):
    def __init__(self):
        super().__init__()
        self.lines: list[str] = []

    def emit(self, record):
        self.lines.append(record.getMessage())


def window(group: str, barrier: str) -> dict:
    from wall_node.gl import GLRenderer, WindowOutput

    lines = Lines()
    logging.getLogger("cave.wall").addHandler(lines)
    logging.getLogger("cave.wall").setLevel(logging.INFO)
    cfg = gs.config(resolution=(64, 48), stereo="frame_sequential")
    cfg = replace(cfg, cluster=replace(cfg.cluster, swap_group=int(group), swap_barrier=int(barrier)))
    items = gs.items_for(cfg, [sphere(2)])
    wall = cfg.wall("front")
    r = GLRenderer(cfg, wall, items, output=WindowOutput(wall, size=(64, 48), fullscreen=False))
    shown = []
    for k in range(4):
        wf = gs.compute(cfg, "front", items, gs.frame(cfg, (-0.03, 1.5, 0.3), (0.03, 1.5, 0.3),
                                                      [gs.translate(0, 1.3, -0.7, 0.3)], parity=k % 2), number=k)  # fmt: skip
        r.render(wf)
        r.present(k)
    shown = list(r.output.shown)
    out = {"stats": r.swap_lock.stats(), "describe": r.swap_lock.describe(), "shown": shown,
           "lines": [line for line in lines.lines if "swap lock" in line]}  # fmt: skip
    r.close()
    return out


if __name__ == "__main__":
    print(json.dumps({"window": window}[sys.argv[1]](*sys.argv[2:])))
