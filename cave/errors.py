"""The one root of this project's errors.

Every error the project raises on purpose derives from :class:`CaveError`, so an entry point
catches exactly "ours" (``except CaveError``) and lets a genuine bug surface as a traceback.
Errors about input (config, tracker bytes, wire messages, logs, meshes) also derive from
``ValueError``; errors about the machine (GL, keys, links) from ``RuntimeError`` or ``OSError``.
"""

from __future__ import annotations


class CaveError(Exception):
    """Root of every error this project raises on purpose."""
