"""The cluster as real processes over 127.0.0.1: lockstep, faults, late join, restarts, CURVE."""

import json

import pytest
import zmq

from cave.wire.protocol import Frame, Message, ObjectState, Swap, encode
from tests.integration.helpers import BARRIER_MS, Proc, cave, cluster_config, jsonl
from tests.timing import scaled

WALLS = ("left", "front", "right")


def wall(start, config, name, tmp_path, *extra, tag=""):
    return start("wall", name, "--config", str(config), "--renderer", "null",
                 "--presented", str(tmp_path / f"presented_{name}{tag}.jsonl"), *extra)  # fmt: skip


def presented(tmp_path, name, tag=""):
    return [r for r in jsonl(tmp_path / f"presented_{name}{tag}.jsonl") if "frame" in r]


def test_three_walls_stay_in_lockstep(procs, tmp_path):
    config = cluster_config(tmp_path)
    walls = [wall(procs, config, n, tmp_path, "--exit-on-bye") for n in WALLS]
    master = procs("master", "--config", str(config), "--frames", "90", "--wait-walls", f"{scaled(20):.1f}",
                   "--stats", str(tmp_path / "stats.jsonl"))  # fmt: skip
    assert master.wait(scaled(60)) == 0, master.text
    for w in walls:
        assert w.wait(scaled(30)) == 0, w.text
    frames = {n: [r["frame"] for r in presented(tmp_path, n)] for n in WALLS}
    assert frames["left"] == frames["front"] == frames["right"] == list(range(90))
    stats = jsonl(tmp_path / "stats.jsonl")
    assert len(stats) == 90 and all(not s["late"] and set(s["ready_ms"]) == set(WALLS) for s in stats)
    # no SWAP before every live wall's READY: each wall presented frame N only after all drew N
    logs = {n: {r["frame"]: r["t"] for r in presented(tmp_path, n)} for n in WALLS}
    rendered = {n: {r["frame"]: r["rendered_t"] for r in presented(tmp_path, n)} for n in WALLS}
    for f in range(90):
        assert min(logs[n][f] for n in WALLS) >= max(rendered[n][f] for n in WALLS)


def test_killed_wall_is_dropped_and_rejoins_after_restart(procs, tmp_path):
    config = cluster_config(tmp_path)
    others = [wall(procs, config, n, tmp_path, "--exit-on-bye") for n in ("front", "right")]
    victim = wall(procs, config, "left", tmp_path, "--exit-on-bye")
    master = procs("master", "--config", str(config), "--frames", "420", "--wait-walls", f"{scaled(20):.1f}",
                   "--stats", str(tmp_path / "stats.jsonl"))  # fmt: skip
    master.expect("wall left joined")
    victim.expect("presented 60 frames")
    victim.kill()
    master.expect(f"wall left missed the {BARRIER_MS} ms barrier")
    again = wall(procs, config, "left", tmp_path, "--exit-on-bye", tag="2")
    master.expect("wall left is back", timeout=scaled(20))
    again.expect("drawing from frame")
    assert master.wait(scaled(60)) == 0
    for w in others + [again]:
        assert w.wait(scaled(30)) == 0
    stats = jsonl(tmp_path / "stats.jsonl")
    dropped = [s for s in stats if "left" in s["late"]]
    assert len(dropped) == 1  # reported once, then left out of the barrier
    k = stats.index(dropped[0])
    assert BARRIER_MS <= dropped[0]["barrier_wait_ms"] < 2 * BARRIER_MS
    assert all("left" not in s["live"] for s in stats[k : k + 5])
    after = [s["barrier_wait_ms"] for s in stats[k + 1 : k + 30]]
    assert max(after) < BARRIER_MS  # the others go on without waiting for the dead wall
    back = [s for s in stats if s["rejoined"] == ["left"]]
    # back in: from the frame after its return, every barrier includes it again
    assert back and all("left" in s["ready_ms"] for s in stats[stats.index(back[0]) + 1 :])
    front = {r["frame"] for r in presented(tmp_path, "front")}
    rejoined = [r["frame"] for r in presented(tmp_path, "left", "2")]
    assert rejoined and set(rejoined) <= front and max(front) == 419


def test_late_wall_draws_from_its_first_frame(procs, tmp_path):
    config = cluster_config(tmp_path)
    early = [wall(procs, config, n, tmp_path, "--exit-on-bye") for n in ("left", "front")]
    for w in early:  # up and running (start-up takes seconds on a loaded machine)
        w.expect("waiting for the master")
    master = procs("master", "--config", str(config), "--frames", "300", "--wait-walls", f"{scaled(3):.1f}")
    master.expect("starting without walls right")
    late = wall(procs, config, "right", tmp_path, "--exit-on-bye")
    first = int(late.expect(r"drawing from frame (\d+)").rsplit(" ", 1)[1])
    master.expect("wall right (joined|is back)")
    assert master.wait(scaled(60)) == 0
    for w in early + [late]:
        assert w.wait(scaled(30)) == 0
    mine = [r["frame"] for r in presented(tmp_path, "right")]
    assert mine and mine[0] >= first > 0
    assert set(mine) <= {r["frame"] for r in presented(tmp_path, "front")}


def front_only(tmp_path, **overrides):
    import yaml

    from tests.integration.helpers import ROOT

    walls = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())["walls"]
    return cluster_config(tmp_path, walls=[w for w in walls if w["name"] == "front"], **overrides)


def test_walls_wait_for_a_restarted_master(procs, tmp_path):
    config = front_only(tmp_path)
    w = wall(procs, config, "front", tmp_path)
    first = procs("master", "--config", str(config), "--frames", "30", "--wait-walls", f"{scaled(20):.1f}")
    w.expect("drawing from frame 0")
    assert first.wait(scaled(30)) == 0
    w.expect("waiting for the master")
    second = procs("master", "--config", str(config), "--frames", "30", "--wait-walls", f"{scaled(20):.1f}")
    w.expect("drawing from frame 0")  # again, from the new master
    assert second.wait(scaled(30)) == 0
    w.kill(sig=15)
    frames = [r["frame"] for r in presented(tmp_path, "front")]
    assert frames.count(0) == 2 and len(frames) == 60
    assert any("waiting" in r for r in jsonl(tmp_path / "presented_front.jsonl"))


def rogue_frames(address, wall_proc, count=60, curve_keys=None) -> bool:
    """Bind a publisher where the master should be and send valid FRAME + SWAP pairs.

    Between sends it waits up to 50 ms for the wall to log that it draws; returns whether it did.
    """
    ctx = zmq.Context()
    pub = ctx.socket(zmq.PUB)
    pub.setsockopt(zmq.LINGER, 0)
    if curve_keys:
        pub.curve_publickey, pub.curve_secretkey = curve_keys
        pub.curve_server = True
    pub.bind(address)
    ident = tuple(float(v) for v in (1, 0, 0, 0, 0, 1, 0, 1.2, 0, 0, 1, -0.5, 0, 0, 0, 1))
    frame = Frame(
        0.0, (0, 1.6, 0.3), (0, 0, 0, 1), (-0.03, 1.5, 0.3), (0.03, 1.5, 0.3), objects=(ObjectState(ident),)
    )
    drew = False
    try:
        for k in range(count):
            pub.send(encode(Message(frame, frame=k)))
            pub.send(encode(Message(Swap(), frame=k)))
            try:
                wall_proc.expect("drawing from frame", timeout=0.05)
                drew = True
            except AssertionError:
                continue
            break
    finally:
        pub.close()
        ctx.term()
    return drew


def test_malformed_messages_are_logged_and_the_wall_keeps_running(procs, tmp_path):
    config = cluster_config(tmp_path)
    w = wall(procs, config, "front", tmp_path)
    w.expect("waiting for the master")
    address = [line for line in config.read_text().splitlines() if "master:" in line][0].split()[-1]
    ctx = zmq.Context()
    pub = ctx.socket(zmq.PUB)
    pub.setsockopt(zmq.LINGER, 0)
    pub.bind(address)
    poller = zmq.Poller()
    for _ in range(200):
        pub.send(b"CAVE\x01\x02garbage")
        pub.send(b"\x00" * 7)
        poller.poll(5)
        if any("bad message ignored" in line for line in w.lines):
            break
        try:
            w.expect("bad message ignored", timeout=0.05)
            break
        except AssertionError:
            continue
    pub.close()
    ctx.term()
    w.expect("bad message ignored")
    assert rogue_frames(address, w)  # the wall still works: it draws what a good publisher sends
    w.kill(sig=15)


def test_curve_only_the_master_key_can_drive_a_wall(procs, tmp_path):
    keys = tmp_path / "keys"
    r = cave("keys", str(keys))
    assert r.returncode == 0, r.stderr
    config = front_only(tmp_path, cluster={"security": {"curve": True, "master_key": str(keys / "master"),
                                                        "wall_keys": str(keys / "walls")}})  # fmt: skip
    address = [line for line in config.read_text().splitlines() if "master:" in line][0].split()[-1]
    w = wall(procs, config, "front", tmp_path, "--exit-on-bye")
    w.expect("waiting for the master")
    assert not rogue_frames(address, w, 40)  # plain publisher: refused
    assert not rogue_frames(address, w, 40, curve_keys=zmq.curve_keypair())  # CURVE, not the master's key
    assert presented(tmp_path, "front") == []
    assert w.p.poll() is None  # still running
    master = procs("master", "--config", str(config), "--frames", "20", "--wait-walls", f"{scaled(20):.1f}")
    assert master.wait(scaled(30)) == 0, master.text
    assert w.wait(scaled(30)) == 0
    assert [r["frame"] for r in presented(tmp_path, "front")] == list(range(20))


def _session(procs, tmp_path, tag: str, fault=None) -> tuple[list[dict], Proc]:
    """Three null walls and a master for 420 frames; ``fault(wall_proc)`` runs while it lasts."""
    import threading

    (tmp_path / tag).mkdir()
    config = cluster_config(tmp_path / tag)
    walls = {n: wall(procs, config, n, tmp_path, "--exit-on-bye", tag=tag) for n in WALLS}
    master = procs("master", "--config", str(config), "--frames", "420", "--wait-walls", f"{scaled(20):.1f}",
                   "--stats", str(tmp_path / f"stats{tag}.jsonl"), "--summary", str(tmp_path / f"summary{tag}.json"))  # fmt: skip
    master.expect("wall left joined")
    done = threading.Event()
    worker = threading.Thread(target=fault, args=(walls["left"], done)) if fault else None
    if worker:
        worker.start()
    try:
        assert master.wait(scaled(90)) == 0, master.text
    finally:
        done.set()
        if worker:
            worker.join(10)
    for w in walls.values():
        w.kill(sig=15)
    return jsonl(tmp_path / f"stats{tag}.jsonl"), master


@pytest.mark.slow
def test_a_flapping_wall_cannot_throttle_the_cave(procs, tmp_path):
    """Wall left stalls for 0.25 s every 0.6 s (a lossy, slow link or an overloaded host); both
    times, like the barrier timeout (BARRIER_MS), scaled to the machine's slowness."""
    import os
    import signal

    def stall(proc, done):
        while not done.wait(scaled(0.35)):  # runs 0.35 s ...
            os.kill(proc.p.pid, signal.SIGSTOP)
            done.wait(scaled(0.25))  # ... stalls 0.25 s, longer than the barrier timeout
            os.kill(proc.p.pid, signal.SIGCONT)

    rough, master = _session(procs, tmp_path, "rough", stall)
    assert len(rough) == 420
    drops = sum(1 for r in rough if "left" in r["late"])
    # with back-off the stalling wall is left out after a few drops; without it, every stall
    # (about 10 in the session) would cost the whole CAVE a barrier timeout
    assert 1 <= drops <= 4, drops
    # the CAVE waited out the barrier timeout only at those drops: while the wall is on probation
    # its stalls cost the others nothing (judged per frame, not by a frame rate the load can move)
    # (frame 0 aside: its barrier waits for every wall's first compute, 0.35 s before the first stall;
    # a clean-clone run had it at the timeout once, at load 1)
    timed_out = [r["frame"] for r in rough if r["frame"] > 0 and r["barrier_wait_ms"] >= 0.75 * BARRIER_MS]
    assert len(timed_out) <= drops, (timed_out, drops)
    assert any(r["probation"] == ["left"] for r in rough)
    summary = json.loads((tmp_path / "summaryrough.json").read_text())
    assert summary["drops"] == {"left": drops}
