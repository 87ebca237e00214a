"""CURVE identity over real sockets: a wall cannot speak for another; plaintext off-host warns."""

from __future__ import annotations

import logging
import time

import pytest

from cave.protocol import HELLO_RECEIVING, Hello, Message, Ready
from cluster.curve import generate
from cluster.sockets import free_port, is_loopback, master_link, new_context, wall_link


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
    return replace(config.cluster, master=f"tcp://127.0.0.1:{free_port()}", ready=f"tcp://127.0.0.1:{free_port()}",
                   security=security)  # fmt: skip


def _collect(link, want: int, timeout: float = 10.0):
    got, deadline = [], time.monotonic() + timeout
    while len(got) < want and time.monotonic() < deadline:
        got += link.inbox.drain(0.05)
    return got


def test_the_master_learns_which_wall_key_signed_each_message(tmp_path, default_config_path):
    from cave.config import load_config

    config = load_config(default_config_path)
    cluster = _cluster(config, tmp_path, curve=True)
    ctx = new_context()
    master = master_link(ctx, cluster, [w.name for w in config.walls])
    front = wall_link(ctx, cluster, "front")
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


def test_plaintext_on_a_non_loopback_address_warns(tmp_path, default_config_path, caplog):
    from dataclasses import replace

    from cave.config import load_config

    config = load_config(default_config_path)
    cluster = replace(_cluster(config, tmp_path, curve=False), master=f"tcp://0.0.0.0:{free_port()}")
    ctx = new_context()
    with caplog.at_level(logging.WARNING, logger="cave.cluster"):
        link = master_link(ctx, cluster)
    link.close()
    ctx.term()
    (line,) = [r.getMessage() for r in caplog.records if "plaintext" in r.getMessage()]
    assert "0.0.0.0" in line and "127.0.0.1" not in line
