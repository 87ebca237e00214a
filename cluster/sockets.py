"""The cluster's ZeroMQ sockets, for the master, the walls and the tracking server.

Topology (DESIGN §4): the master binds a PUB socket at ``cluster.master`` (FRAME, SWAP, BYE to
every wall) and a PULL socket at ``cluster.ready`` (HELLO, READY, BYE from the walls); each wall
connects a SUB and a PUSH. The tracking server binds a PUB of SAMPLE messages that the master's
``server`` source subscribes to. Nothing queues without bound: PUB drops for a peer that stops
reading once its high-water mark is reached, a wall's PUSH keeps at most a few READYs and
never queues for a master that is not connected (``IMMEDIATE``), and every receiving socket
refuses messages over its size limit.

CURVE (``cluster.security.curve: true``; keys from ``cave keys DIR``): both master sockets are
CURVE servers with the master's key pair, and a ZAP authenticator admits only the public keys
in ``wall_keys`` (so only listed walls can subscribe or send READY) and reports each sender's
key, so the master can check that a wall speaks only for itself; walls are CURVE clients that
require the master's public key (so they accept FRAME and SWAP only from the master).

Plaintext beyond loopback is refused (:func:`check_exposure`, as Redis' protected mode): a
master or tracking server without CURVE that would bind anything but loopback does not start
unless ``cluster.security: {plaintext: true}`` says so (and then it warns), since in plaintext
anyone on that network can send HELLO and READY as any wall, or read every FRAME and sample.

Contexts are always passed in (:func:`new_context` makes one per process).
"""

from __future__ import annotations

import ipaddress
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import zmq

from cave.config import Cluster, Security
from cave.wire.protocol import Message, encode
from cluster.curve import (
    MONITOR,
    SecurityError,
    load_key,
    master_key_path,
    monitor_key_path,
    wall_key_path,
    wall_public_keys,
)
from cluster.inbox import Inbox

log = logging.getLogger("cave.cluster")
PUB_HWM = 64
SUB_HWM = 64
READY_HWM = 256
PUSH_HWM = 8
SAMPLE_HWM = 1000
SAMPLE_MAX_BYTES = 1 << 16

__all__ = ["SecurityError", "Outbox", "MasterLink", "WallLink", "new_context", "master_link", "wall_link", "monitor_link",
           "sample_publisher", "sample_subscriber", "bind_random", "check_exposure"]  # fmt: skip


def new_context() -> zmq.Context:
    """The one ZeroMQ context of a process (never ``Context.instance()``)."""
    return zmq.Context()


class Outbox:
    """Send encoded messages on one socket; never blocks (a full queue drops the message)."""

    def __init__(self, sock: zmq.Socket):
        self.sock = sock
        self.dropped = 0

    def send(self, message: Message) -> bool:
        try:
            self.sock.send(encode(message), zmq.NOBLOCK)
        except zmq.Again:
            self.dropped += 1  # no peer (IMMEDIATE) or its queue is full: the message is only useful now
            return False
        return True

    def send_last(self, message: Message, linger_s: float = 0.5) -> None:
        """Send a goodbye that may outlive the socket by up to ``linger_s``."""
        try:
            self.sock.setsockopt(zmq.LINGER, int(linger_s * 1000))
            self.sock.send(encode(message), zmq.NOBLOCK)
        except zmq.ZMQError:
            pass

    def close(self) -> None:
        self.sock.close()


def _common(sock: zmq.Socket, max_bytes: int | None = None) -> None:
    sock.setsockopt(zmq.LINGER, 0)
    if max_bytes:
        sock.setsockopt(zmq.MAXMSGSIZE, max_bytes)


@dataclass
class MasterLink:
    """The master's end: ``out`` publishes to every wall, ``inbox`` collects from them."""

    out: Outbox
    inbox: Inbox
    auth: object | None = None
    #: CURVE public key (Z85) -> wall name; empty in plaintext mode
    wall_keys: dict[str, str] = field(default_factory=dict)
    #: the addresses actually bound (a configured port ``*`` becomes the port the system chose)
    endpoints: tuple[str, str] = ("", "")
    #: CURVE on: every HELLO, READY and BYE must come from the key of the wall it names
    curve: bool = False

    def close(self) -> None:
        self.out.close()
        self.inbox.close()
        if self.auth is not None:
            self.auth.stop()  # type: ignore[attr-defined]


def master_link(ctx: zmq.Context, cluster: Cluster, walls: list[str] | None = None) -> MasterLink:
    """Bind the master's sockets at the configured addresses (``tcp://HOST:*`` picks free ports).

    Raises :class:`SecurityError` for missing or invalid keys and ``OSError`` when an address
    cannot be bound; nothing is left open then (so the context can be terminated).
    """
    curve = cluster.security.curve
    check_exposure((cluster.master, cluster.ready), cluster.security, "the master", curve,
                   "anyone on that network can send HELLO and READY as any wall or read every FRAME")  # fmt: skip
    keys: dict[str, str] = {}
    if curve:
        public, secret = load_key(master_key_path(cluster), secret=True)
        folder = Path(cluster.security.wall_keys)
        if not folder.is_dir():
            raise SecurityError(f"wall key folder {str(folder)!r} does not exist")
        keys = {k.decode("ascii"): name for k, name in wall_public_keys(cluster, walls or []).items()}
        for name in sorted(set(walls or []) - set(keys.values())):
            log.warning("wall %s has no public key in %s: it cannot take part (make keys with `cave keys DIR`)",
                        name, folder)  # fmt: skip
    auth = None
    pub = ctx.socket(zmq.PUB)
    pull = ctx.socket(zmq.PULL)
    try:
        _common(pub)
        _common(pull, cluster.max_message_bytes)
        pub.setsockopt(zmq.SNDHWM, PUB_HWM)
        pull.setsockopt(zmq.RCVHWM, READY_HWM)
        if curve:
            from zmq.auth.thread import ThreadAuthenticator

            for sock in (pub, pull):
                try:
                    sock.curve_secretkey, sock.curve_publickey, sock.curve_server = secret, public, True
                except zmq.ZMQError:
                    raise SecurityError(f"CURVE key {str(master_key_path(cluster))!r} is not a valid key") from None
            auth = ThreadAuthenticator(ctx)
            auth.start()
            auth.configure_curve_callback(domain="*", credentials_provider=_AllowedKeys(keys))
        try:
            pub.bind(cluster.master)
            pull.bind(cluster.ready)
        except zmq.ZMQError as exc:
            raise OSError(f"cannot bind the cluster sockets {cluster.master} / {cluster.ready}: {exc}") from None
    except BaseException:
        pub.close(linger=0)
        pull.close(linger=0)
        if auth is not None:
            auth.stop()
        raise
    bound = (_endpoint(pub), _endpoint(pull))
    return MasterLink(Outbox(pub), Inbox(pull, "master", identify=curve), auth, keys, bound, curve)


class _AllowedKeys:
    """The ZAP handler's CURVE check: the configured walls' public keys and the monitor's, no other."""

    def __init__(self, keys: dict[str, str]):
        self.keys = frozenset(k.encode("ascii") for k in keys)

    def callback(self, domain: str, key: bytes) -> bool:
        return key in self.keys


def check_exposure(addresses: Sequence[str], security: Security, who: str, encrypted: bool, risk: str,
                   can_curve: bool = True) -> None:
    """Refuse to bind plaintext sockets beyond loopback unless ``cluster.security.plaintext``.

    ``who`` names the process (``"the master"``), ``encrypted`` whether its sockets use CURVE
    (then any address is fine), ``risk`` what anyone on the network could then do, ``can_curve``
    whether CURVE is a remedy for it (the tracking server has none). Raises
    :class:`SecurityError` (one line naming ``cluster.security``) before anything is bound; with
    ``plaintext: true`` it logs one warning instead."""
    exposed = [a for a in addresses if not encrypted and not is_loopback(a)]
    if not exposed:
        return
    where = " and ".join(exposed)
    if not security.plaintext:
        remedy = "set cluster.security.curve (keys from `cave keys DIR`), bind a loopback address," if can_curve \
            else "bind a loopback address (it has no CURVE)"
        raise SecurityError(f"{who} would bind {where} in plaintext, where {risk}; refusing to start: {remedy} or "
                            "accept it with cluster.security: {plaintext: true}")  # fmt: skip
    log.warning("%s is plaintext on %s (cluster.security.plaintext: true): %s", who, where, risk)


def _endpoint(sock: zmq.Socket) -> str:
    value = sock.getsockopt(zmq.LAST_ENDPOINT)
    return value.decode() if isinstance(value, bytes) else str(value)


def is_loopback(address: str) -> bool:
    """Whether a ZeroMQ address stays on this host (ipc, inproc, or tcp on a loopback address)."""
    if address.startswith(("ipc://", "inproc://")):
        return True
    host = address.split("://", 1)[-1].rsplit(":", 1)[0].strip("[]")
    if host in ("localhost", "::1"):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name or an interface (*, eth0): it may be reachable from outside


@dataclass
class WallLink:
    """A wall's end: ``inbox`` receives from the master, ``out`` answers it."""

    inbox: Inbox
    out: Outbox

    def close(self) -> None:
        self.inbox.close()
        self.out.close()


def wall_link(ctx: zmq.Context, cluster: Cluster, wall: str) -> WallLink:
    """Connect a wall's sockets to the master (raises :class:`SecurityError` for bad keys)."""
    return _link(ctx, cluster, wall, wall_key_path(cluster, wall) if cluster.security.curve else None)


def monitor_link(ctx: zmq.Context, cluster: Cluster) -> WallLink:
    """A subscription to the master's FRAMEs for a monitor (``cave view``): with CURVE it uses the
    monitor key pair (:func:`cluster.curve.monitor_key_path`), which the master accepts but never
    counts as a wall. Send nothing on its ``out``."""
    return _link(ctx, cluster, MONITOR, monitor_key_path(cluster) if cluster.security.curve else None)


def _link(ctx: zmq.Context, cluster: Cluster, wall: str, key: Path | None) -> WallLink:
    if cluster.security.curve:
        assert key is not None
        server_public, _ = load_key(master_key_path(cluster), secret=False)
        public, secret = load_key(key, secret=True)
    sub = ctx.socket(zmq.SUB)
    push = ctx.socket(zmq.PUSH)
    _common(sub, cluster.max_message_bytes)
    _common(push)
    sub.setsockopt(zmq.RCVHWM, SUB_HWM)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    push.setsockopt(zmq.SNDHWM, PUSH_HWM)
    push.setsockopt(zmq.IMMEDIATE, 1)
    if cluster.security.curve:
        for sock in (sub, push):
            sock.curve_secretkey, sock.curve_publickey, sock.curve_serverkey = secret, public, server_public
    try:
        sub.connect(cluster.master)
        push.connect(cluster.ready)
    except zmq.ZMQError as exc:
        sub.close(linger=0)
        push.close(linger=0)
        raise OSError(f"cannot connect to the master at {cluster.master} / {cluster.ready}: {exc}") from None
    return WallLink(Inbox(sub, f"wall {wall}"), Outbox(push))


def sample_publisher(ctx: zmq.Context, address: str) -> Outbox:
    """The tracking server's PUB of SAMPLE messages, bound at ``address``."""
    sock = ctx.socket(zmq.PUB)
    _common(sock)
    sock.setsockopt(zmq.SNDHWM, SAMPLE_HWM)
    try:
        sock.bind(address)
    except zmq.ZMQError as exc:
        sock.close()
        raise OSError(f"cannot bind the tracking server at {address}: {exc}") from None
    return Outbox(sock)


def sample_subscriber(
    ctx: zmq.Context, address: str, max_bytes: int = SAMPLE_MAX_BYTES, reconnect_max_s: float = 10.0
) -> Inbox:
    """A SUB of a tracking server's SAMPLE messages, connected to ``address``.

    ZeroMQ reconnects by itself for as long as the socket lives, from 100 ms, doubling up to
    ``reconnect_max_s``, so a server that starts later or restarts is picked up.
    """
    sock = ctx.socket(zmq.SUB)
    _common(sock, max_bytes)
    sock.setsockopt(zmq.RECONNECT_IVL_MAX, int(reconnect_max_s * 1000))
    sock.setsockopt(zmq.RCVHWM, SAMPLE_HWM)
    sock.setsockopt(zmq.SUBSCRIBE, b"")
    try:
        sock.connect(address)
    except zmq.ZMQError as exc:
        sock.close(linger=0)
        raise OSError(f"cannot connect to the tracking server at {address!r}: {exc}") from None
    return Inbox(sock, "tracking server")


def bind_random(sock: zmq.Socket, host: str = "127.0.0.1") -> str:
    """Bind ``sock`` to a free port of ``host`` (no probe-then-bind race); returns the address."""
    port = sock.bind_to_random_port(f"tcp://{host}")
    return f"tcp://{host}:{port}"


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that is free on ``host`` now, for addresses handed to other processes.

    Probe-then-bind: another program may take the port before the child binds it. In-process
    sockets use :func:`bind_random` instead; launchers keep this for child processes.
    """
    import socket

    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])
