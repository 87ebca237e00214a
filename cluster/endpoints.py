"""The endpoints file: where a master bound its FRAME and READY sockets (``--endpoints FILE``).

Written by ``cave master`` and ``cave replay`` once their sockets are bound (ports given as
``*`` are only known then), read by walls started with ``--master-endpoints FILE``. JSON
``{"master": ADDRESS, "ready": ADDRESS}``, written whole: a reader never sees half a file.
"""

from __future__ import annotations

import json
import os
from pathlib import Path


def write_endpoints(path: str, endpoints: tuple[str, str]) -> None:
    """``{"master": ..., "ready": ...}``, written whole (a reader never sees half a file)."""
    target = Path(path)
    part = target.with_name(target.name + ".part")
    part.write_text(json.dumps({"master": endpoints[0], "ready": endpoints[1]}))
    os.replace(part, target)
