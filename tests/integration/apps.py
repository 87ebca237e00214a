"""Applications the integration tests run in real master and wall processes (``cave.app``).

``EventLog`` writes, on every wall, one JSON line per frame the wall handles: the frame number,
the events' (seq, kind, button, data), the state, the frame's clock (t, dt, seed) and two draws
of ``frame.rng()``, into ``options.out/app_<wall>.jsonl``; on the master it sends a message every
``every`` frames and keeps a counter, the update's dt and two draws of ``update.rng()`` in its state.
"""

from __future__ import annotations

import json
from pathlib import Path

from cave.app import HighlightViewer


class EventLog(HighlightViewer):
    payload_version = 3

    def start(self, master):
        master.state["count"] = 0
        master.state["started"] = True

    def update(self, master, update):
        master.state["count"] += 1
        master.state["dt"], master.state["noise"] = update.dt, update.rng().random(2).tolist()
        master.state["presses"] = master.state.get("presses", 0) + sum(e.kind == "press" for e in update.events)
        every = int(self.options.get("every", 7))
        if update.frame % every == 0:
            master.send({"from_frame": update.frame})
        blob = int(self.options.get("blob_at", -1))
        if blob >= 0 and update.frame >= blob:
            master.state["blob"] = "x" * int(self.options.get("blob_bytes", 100000))
        elif "blob" in master.state:
            del master.state["blob"]

    def frame(self, wall, frame):
        out = Path(self.options["out"]) / f"app_{wall.name}.jsonl"
        row = {"frame": frame.number, "state": {k: v for k, v in frame.state.items() if k != "blob"},
               "events": [[e.seq, e.kind, e.button, e.frame, e.data] for e in frame.events],
               "t": frame.t, "dt": frame.dt, "seed": frame.seed, "noise": frame.rng().random(2).tolist()}
        with out.open("a", encoding="utf-8") as f:
            f.write(json.dumps(row) + "\n")


class Clumsy(HighlightViewer):
    """An application with bugs on both sides: its update fails from frame 5, its draw always."""

    def update(self, master, update):
        if update.frame >= 5:
            raise ZeroDivisionError("update bug")

    def draw(self, wall, eye):
        raise RuntimeError("draw bug")
