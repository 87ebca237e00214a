"""``cave replay`` to the walls runs the master's barrier (:mod:`master.conductor`): with CURVE, a
READY (or HELLO) that names a wall other than the one whose key signed it counts for nobody.

The session is written here (a few FRAMEs composed from the bundled scene); the only "wall" is
this test: wall left (its own key) says HELLO and nothing more; wall front (its own key) answers
every FRAME as front and as left.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import replace
from pathlib import Path

import yaml

from cave.config import load_config
from cave.wire.protocol import FRAME, HELLO_RECEIVING, Hello, Message, Ready, encode
from cave.wire.session import SessionWriter
from tests.integration.helpers import cave, cluster_config
from tests.timing import scaled

FRAMES = 5


def _session(config_path: Path, path: Path) -> None:
    from cave.frame.compose import FrameComposer

    composer = FrameComposer(load_config(config_path))
    with SessionWriter(path, config_path) as w:
        for k in range(FRAMES):
            w.write(encode(Message(composer.compose(k), frame=k)), now=k / 60)


def test_a_replay_ignores_a_ready_signed_by_another_walls_key(tmp_path):
    from cluster.sockets import new_context, wall_link

    keys = tmp_path / "keys"
    assert cave("keys", str(keys)).returncode == 0
    security = {"curve": True, "master_key": str(keys / "master"), "wall_keys": str(keys / "walls")}
    path = cluster_config(tmp_path, cluster={"security": security, "barrier_timeout_ms": 2000,
                                             "master": "tcp://127.0.0.1:*", "ready": "tcp://127.0.0.1:*"})  # fmt: skip
    data = yaml.safe_load(path.read_text())
    data["walls"] = [w for w in data["walls"] if w["name"] in ("front", "left")]
    path.write_text(yaml.safe_dump(data))
    session, endpoints, summary = tmp_path / "session.jsonl", tmp_path / "endpoints.json", tmp_path / "summary.json"
    _session(path, session)

    from tools.replay import main

    done: list[int] = []
    replay = threading.Thread(target=lambda: done.append(main(
        [str(session), "--config", str(path), "--speed", "0", "--wait-walls", f"{scaled(60):.1f}",
         "--endpoints", str(endpoints), "--summary", str(summary)])), daemon=True)  # fmt: skip
    replay.start()
    ctx = new_context()
    deadline = time.monotonic() + scaled(60)
    try:
        while not endpoints.is_file() and replay.is_alive() and time.monotonic() < deadline:
            replay.join(0.01)  # the replay writes the file once its sockets are bound
        master, ready = json.loads(endpoints.read_text()).values()
        config = load_config(path)
        cluster = replace(config.cluster, master=master, ready=ready)
        front, left = wall_link(ctx, cluster, "front"), wall_link(ctx, cluster, "left")  # each its own key
        answered, hello = 0, {"front": False, "left": False}
        while replay.is_alive() and time.monotonic() < deadline:
            for name, link in (("front", front), ("left", left)):
                for r in link.inbox.drain(0.02):
                    if not hello[name]:  # to the first heartbeat: both walls join, the FRAMEs start
                        hello[name] = link.out.send(Message(Hello(name), flags=HELLO_RECEIVING))
                    if name == "front" and r.message.kind == FRAME:  # front answers, also for left
                        n = r.message.frame
                        front.out.send(Message(Ready("front", 0, 1.0), frame=n))
                        answered += front.out.send(Message(Ready("left", 0, 1.0), frame=n))
        front.close()
        left.close()
    finally:
        ctx.term()
    replay.join(scaled(30))
    assert done and not replay.is_alive()
    s = json.loads(summary.read_text())
    assert s["frames"] == FRAMES and answered > 0
    assert s["ready_by_wall"].get("front", 0) >= 1  # its own READYs count
    assert "left" not in s["ready_by_wall"]  # front's key cannot answer for left
