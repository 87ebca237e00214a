"""CURVE key files for the cluster (``cave keys DIR`` writes them).

Layout: ``DIR/master.key`` (public) and ``DIR/master.key_secret``; ``DIR/walls/<wall>.key`` and
``DIR/walls/<wall>.key_secret`` for every wall. walls.yaml names them as
``cluster.security: {curve: true, master_key: DIR/master, wall_keys: DIR/walls}``.
"""

from __future__ import annotations

import os
from pathlib import Path

import zmq.auth

from cave.config import Cluster
from cave.errors import CaveError


class SecurityError(CaveError, RuntimeError):
    """CURVE is on but a key file is missing or unreadable."""


def master_key_path(cluster: Cluster) -> Path:
    return Path(cluster.security.master_key + ".key")


def wall_key_path(cluster: Cluster, wall: str) -> Path:
    return Path(cluster.security.wall_keys) / f"{wall}.key"


#: The name the master gives the monitor key (``cave view``): no wall can be named so ("(" is
#: not allowed in a wall name), so a monitor may subscribe but never speaks for a wall.
MONITOR = "(monitor)"


def monitor_key_path(cluster: Cluster) -> Path:
    """``monitor.key`` beside the master's key (``cave keys`` writes it): ``cave view``'s key pair."""
    return Path(cluster.security.master_key).parent / "monitor.key"


def load_key(path: Path, secret: bool) -> tuple[bytes, bytes | None]:
    """(public, secret) Z85 keys of ``path`` (``path`` + ``_secret`` when ``secret``)."""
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


def wall_public_keys(cluster: Cluster, walls: list[str]) -> dict[bytes, str]:
    """Public key (Z85) -> wall name, for every wall whose key file exists, and the monitor key
    (:data:`MONITOR`) when there is one."""
    out: dict[bytes, str] = {}
    for name in walls:
        path = wall_key_path(cluster, name)
        if path.is_file():
            out[load_key(path, secret=False)[0]] = name
    monitor = monitor_key_path(cluster)
    if monitor.is_file():
        out.setdefault(load_key(monitor, secret=False)[0], MONITOR)
    return out


def generate(folder: Path, name: str) -> tuple[Path, Path]:
    """Write a new key pair ``folder/name.key`` and ``folder/name.key_secret`` (mode 0600)."""
    # The secret file exists with mode 0600 before a key is written into it (writing keeps the
    # mode), so the secret is never readable by others, not even for a moment.
    # A symlink planted at the secret's name (a shared key folder) is refused, never followed.
    target = Path(folder) / f"{name}.key_secret"
    try:
        fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW, 0o600)
    except OSError as exc:
        raise SecurityError(f"cannot write the secret key {str(target)!r}: {exc.strerror or exc}") from None
    try:
        os.fchmod(fd, 0o600)  # an existing file keeps its old mode through O_CREAT
    finally:
        os.close(fd)
    old = os.umask(0o077)  # whatever the key library creates besides is private too
    try:
        public, secret = zmq.auth.create_certificates(str(folder), name)
    finally:
        os.umask(old)
    os.chmod(secret, 0o600)
    os.chmod(public, 0o644)
    return Path(public), Path(secret)
