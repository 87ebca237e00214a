"""CURVE identity over real sockets: a wall cannot speak for another; plaintext off-host is refused
(or, where walls.yaml allows it, warned about)."""

from __future__ import annotations

import logging
import time

import pytest

from cave.wire.protocol import HELLO_RECEIVING, Hello, Message, Ready
from cluster.curve import generate
from cluster.sockets import is_loopback, master_link, new_context, wall_link
from tests.timing import scaled


def _cluster(config, tmp_path, curve: bool):
    from dataclasses import replace

    keys = tmp_path / "keys"
    walls = keys / "walls"
    if curve:
        walls.mkdir(parents=True)
        generate(keys, "master")
        for w in config.walls:
            generate(walls, w.name)
    security = replace(config.cluster.security, curve=curve, master_key=str(keys / "master"), wall_keys=str(walls))
    return replace(config.cluster, master="tcp://127.0.0.1:*", ready="tcp://127.0.0.1:*", security=security)


def _collect(link, want: int, timeout: float = 10.0):
    got, deadline = [], time.monotonic() + scaled(timeout)
    while len(got) < want and time.monotonic() < deadline:
        got += link.inbox.drain(0.05)
    return got


def test_the_master_learns_which_wall_key_signed_each_message(tmp_path, default_config_path):
    from dataclasses import replace

    from cave.config import load_config

    config = load_config(default_config_path)
    cluster = _cluster(config, tmp_path, curve=True)
    ctx = new_context()
    master = master_link(ctx, cluster, [w.name for w in config.walls])
    front = wall_link(ctx, replace(cluster, master=master.endpoints[0], ready=master.endpoints[1]), "front")
    try:
        # wall front, with its own key, says HELLO and READY as itself and as left
        for body in (Hello("front"), Hello("left"), Ready("left", 0, 1.0), Ready("front", 0, 1.0)):
            while not front.out.send(Message(body, flags=HELLO_RECEIVING)):  # IMMEDIATE: until connected
                front.inbox.drain(0.01)
        got = _collect(master, 4)
        assert [(r.message.body.name, master.wall_keys[r.peer]) for r in got] == [
            ("front", "front"), ("left", "front"), ("left", "front"), ("front", "front")]  # fmt: skip
    finally:
        front.close()
        master.close()
        ctx.term()


@pytest.mark.parametrize(("address", "loopback"), [("tcp://127.0.0.1:5550", True), ("tcp://localhost:1", True),
                         ("tcp://[::1]:5", True), ("ipc:///tmp/x", True), ("tcp://*:5550", False),
                         ("tcp://10.0.0.2:5550", False), ("tcp://render1:5550", False)])  # fmt: skip
def test_loopback_addresses(address, loopback):
    assert is_loopback(address) is loopback


def test_plaintext_on_a_non_loopback_address_warns_when_the_config_allows_it(tmp_path, default_config_path, caplog):
    from dataclasses import replace

    from cave.config import load_config

    config = load_config(default_config_path)
    cluster = replace(_cluster(config, tmp_path, curve=False), master="tcp://0.0.0.0:*")
    cluster = replace(cluster, security=replace(cluster.security, plaintext=True))
    ctx = new_context()
    with caplog.at_level(logging.WARNING, logger="cave.cluster"):
        link = master_link(ctx, cluster)
    link.close()
    ctx.term()
    (line,) = [r.getMessage() for r in caplog.records if "plaintext" in r.getMessage()]
    assert "0.0.0.0" in line and "127.0.0.1" not in line


def test_cave_master_on_every_interface_without_curve_refuses_to_start_in_one_line(tmp_path):
    """The real command: exit 2 and one line naming cluster.security, before it binds anything."""
    from tests.integration.helpers import cave, cluster_config, free_port

    port = free_port()
    config = cluster_config(tmp_path, cluster={"master": f"tcp://0.0.0.0:{port}"})
    done = cave("master", "--config", str(config), "--frames", "1")
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [
        f"error: the master would bind tcp://0.0.0.0:{port} in plaintext, where anyone on that network can send "
        "HELLO and READY as any wall or read every FRAME; refusing to start: set cluster.security.curve (keys from "
        "`cave keys DIR`), bind a loopback address, or accept it with cluster.security: {plaintext: true}"]  # fmt: skip


@pytest.mark.slow
def test_an_impostor_with_its_own_key_counts_for_nobody(tmp_path):
    """Real master and walls with CURVE; a process holding wall front's key answers as left."""
    import json
    from dataclasses import replace

    from cave.config import load_config
    from cave.wire.protocol import FRAME
    from tests.integration.helpers import Proc, cave, cluster_config, jsonl

    keys = tmp_path / "keys"
    assert cave("keys", str(keys)).returncode == 0
    config_path = cluster_config(tmp_path, cluster={"security": {"curve": True, "master_key": str(keys / "master"),
                                                                 "wall_keys": str(keys / "walls")}})  # fmt: skip
    config = load_config(config_path)
    walls = [Proc("wall", n, "--config", str(config_path), "--renderer", "null", "--exit-on-bye") for n in ("front", "right")]
    for w in walls:  # up before the master: it then waits only for left, which never comes
        w.expect("waiting for the master")
    master = Proc("master", "--config", str(config_path), "--frames", "120", "--wait-walls", f"{scaled(3):.1f}",
                  "--stats", str(tmp_path / "stats.jsonl"), "--summary", str(tmp_path / "summary.json"))  # fmt: skip
    ctx = new_context()
    impostor = wall_link(ctx, replace(config.cluster), "front")  # front's own key pair
    try:
        master.expect("wall front joined")
        answered = 0
        deadline = time.monotonic() + scaled(60)
        while master.p.poll() is None and time.monotonic() < deadline:
            for r in impostor.inbox.drain(0.05):
                if r.message.kind == FRAME:
                    impostor.out.send(Message(Hello("left"), flags=HELLO_RECEIVING))
                    answered += impostor.out.send(Message(Ready("left", 0, 1.0), frame=r.message.frame))
        assert master.wait(scaled(30)) == 0, master.text
    finally:
        impostor.close()
        ctx.term()
        for w in walls:
            w.kill(sig=15)
    rows = jsonl(tmp_path / "stats.jsonl")
    assert len(rows) == 120 and answered > 50
    assert all("left" not in r["ready_ms"] and "left" not in r["live"] for r in rows)  # 0 frames for left
    # the real walls count, judged frame by frame: a live one that did not answer in time is late,
    # never silently missing (under load the first frame can be late and a wall readmitted later)
    for r in rows:
        assert ({"front", "right"} & set(r["live"])) - set(r["ready_ms"]) <= set(r["late"]), r
    assert any({"front", "right"} <= set(r["ready_ms"]) for r in rows)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["impostors"] >= answered
    assert "signed by wall front's key: ignored" in master.text


def test_a_missing_or_invalid_master_key_is_one_error_and_leaves_nothing_open(tmp_path, default_config_path):
    import threading
    from dataclasses import replace

    from cave.config import load_config
    from cluster.curve import SecurityError

    config = load_config(default_config_path)
    cluster = _cluster(config, tmp_path, curve=True)
    secret = tmp_path / "keys" / "master.key_secret"
    for damage in ("truncate", "remove"):
        if damage == "truncate":
            text = secret.read_text()
            secret.write_text(text.replace(text.split('secret-key = "')[1][:40], "tooshort"))
        else:
            secret.unlink()
        ctx = new_context()
        with pytest.raises(SecurityError):
            master_link(ctx, replace(cluster), [w.name for w in config.walls])
        done = threading.Event()
        threading.Thread(target=lambda c=ctx, d=done: (c.term(), d.set()), daemon=True).start()
        assert done.wait(scaled(5.0)), f"{damage}: the context could not be terminated (a socket was left open)"


def test_a_malformed_tracking_server_address_is_one_error(tmp_path):
    from cluster.sockets import sample_subscriber

    ctx = new_context()
    with pytest.raises(OSError, match="cannot connect to the tracking server at 'localhost:5560'"):
        sample_subscriber(ctx, "localhost:5560")
    ctx.term()
