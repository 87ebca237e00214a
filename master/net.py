"""The cluster's ZeroMQ sockets, for the master and the walls, with optional CURVE security.

Topology (DESIGN §4): the master binds a PUB socket at ``cluster.master`` (FRAME, SWAP, BYE to
every wall) and a PULL socket at ``cluster.ready`` (HELLO, READY, BYE from the walls); each wall
connects a SUB and a PUSH. Nothing queues without bound: PUB drops for a wall that stops
reading once its high-water mark is reached, a wall's PUSH keeps at most a few READYs and
never queues for a master that is not connected (``IMMEDIATE``), and every receiving socket
refuses messages over ``cluster.max_message_bytes``.

CURVE (``cluster.security.curve: true``; keys from ``cave keys DIR``): both master sockets are
CURVE servers with the master's key pair, and a ZAP authenticator admits only the public keys
in ``wall_keys`` (so only listed walls can subscribe or send READY); walls are CURVE clients
that require the master's public key (so they accept FRAME and SWAP only from the master).
"""

from __future__ import annotations

import logging
from pathlib import Path

import zmq

from cave.config import Cluster

log = logging.getLogger("cave.net")
PUB_HWM = 64
SUB_HWM = 64
READY_HWM = 256


class SecurityError(RuntimeError):
    """CURVE is on but a key file is missing or unreadable."""


def _load(path: Path, secret: bool):
    import zmq.auth

    target = path.with_name(path.name + ("_secret" if secret else ""))
    if not target.is_file():
        raise SecurityError(f"CURVE key file {str(target)!r} is missing (make keys with `cave keys DIR`)")
    try:
        public, private = zmq.auth.load_certificate(str(target))
    except (ValueError, OSError) as exc:
        raise SecurityError(f"CURVE key file {str(target)!r} is not readable: {exc}") from None
    if secret and private is None:
        raise SecurityError(f"CURVE key file {str(target)!r} holds no secret key")
    return public, private


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that is free on ``host`` now (for local runs and tests)."""
    import socket

    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def master_key_path(cluster: Cluster) -> Path:
    return Path(cluster.security.master_key + ".key")


def wall_key_path(cluster: Cluster, wall: str) -> Path:
    return Path(cluster.security.wall_keys) / f"{wall}.key"


def _common(sock, max_bytes: int | None = None) -> None:
    sock.setsockopt(zmq.LINGER, 0)
    if max_bytes:
        sock.setsockopt(zmq.MAXMSGSIZE, max_bytes)


def master_sockets(ctx: zmq.Context, cluster: Cluster):
    """(pub, pull, authenticator or None), bound at the configured addresses."""
    auth = None
    pub = ctx.socket(zmq.PUB)
    pull = ctx.socket(zmq.PULL)
    _common(pub)
    _common(pull, cluster.max_message_bytes)
    pub.setsockopt(zmq.SNDHWM, PUB_HWM)
    pull.setsockopt(zmq.RCVHWM, READY_HWM)
    if cluster.security.curve:
        from zmq.auth.thread import ThreadAuthenticator

        public, secret = _load(master_key_path(cluster), secret=True)
        keys = Path(cluster.security.wall_keys)
        if not keys.is_dir():
            raise SecurityError(f"wall key folder {str(keys)!r} does not exist")
        auth = ThreadAuthenticator(ctx)
        auth.start()
        auth.configure_curve(domain="*", location=str(keys))
        for sock in (pub, pull):
            sock.curve_secretkey, sock.curve_publickey, sock.curve_server = secret, public, True
    try:
        pub.bind(cluster.master)
        pull.bind(cluster.ready)
    except zmq.ZMQError as exc:
        pub.close()
        pull.close()
        if auth:
            auth.stop()
        raise OSError(f"cannot bind the cluster sockets {cluster.master} / {cluster.ready}: {exc}") from None
    return pub, pull, auth


def wall_sockets(ctx: zmq.Context, cluster: Cluster, wall: str):
    """(sub, push) connected to the master."""
    sub = ctx.socket(zmq.SUB)
    push = ctx.socket(zmq.PUSH)
    _common(sub, cluster.max_message_bytes)
    _common(push)
    sub.setsockopt(zmq.RCVHWM, SUB_HWM)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    push.setsockopt(zmq.SNDHWM, 8)
    push.setsockopt(zmq.IMMEDIATE, 1)
    if cluster.security.curve:
        server_public, _ = _load(master_key_path(cluster), secret=False)
        public, secret = _load(wall_key_path(cluster, wall), secret=True)
        for sock in (sub, push):
            sock.curve_secretkey, sock.curve_publickey, sock.curve_serverkey = secret, public, server_public
    sub.connect(cluster.master)
    push.connect(cluster.ready)
    return sub, push
