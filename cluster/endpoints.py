"""The endpoints file: where a master bound its FRAME and READY sockets (``--endpoints FILE``).

Written by ``cave master`` and ``cave replay`` once their sockets are bound (ports given as
``*`` are only known then), read by walls started with ``--master-endpoints FILE``
(:func:`wait_for_endpoints`, after their scene is loaded). JSON
``{"master": ADDRESS, "ready": ADDRESS}``, written whole: a reader never sees half a file.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from cave.errors import CaveError

#: how long a wall waits for ``--master-endpoints`` (s), and how often it looks
ENDPOINTS_TIMEOUT_S = 120.0
ENDPOINTS_POLL_S = 0.01


class EndpointsError(CaveError, ValueError):
    """No endpoints file appeared in time (one line naming the file)."""


def write_endpoints(path: str, endpoints: tuple[str, str]) -> None:
    """``{"master": ..., "ready": ...}``, written whole (a reader never sees half a file)."""
    target = Path(path)
    part = target.with_name(target.name + ".part")
    part.write_text(json.dumps({"master": endpoints[0], "ready": endpoints[1]}))
    os.replace(part, target)


def wait_for_endpoints(path: str, timeout: float = ENDPOINTS_TIMEOUT_S) -> tuple[str, str]:
    """The (FRAME, READY) addresses in a master's endpoints file, once it is there.

    Raises :class:`EndpointsError` when it does not appear within ``timeout`` seconds.
    """
    deadline = time.monotonic() + timeout
    while True:
        try:
            d = json.loads(Path(path).read_text(encoding="utf-8"))
            return str(d["master"]), str(d["ready"])
        except (OSError, ValueError, KeyError, TypeError):
            pass  # not written yet (the master writes it whole: a reader never sees half a file)
        if time.monotonic() >= deadline:
            raise EndpointsError(f"--master-endpoints {path}: no master wrote its addresses there "
                                 f"within {timeout:g} s")  # fmt: skip
        time.sleep(ENDPOINTS_POLL_S)
