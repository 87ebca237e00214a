"""The bundled CAVE: the repository's ``config/`` folder (walls.yaml, the demo log), in a checkout or a wheel."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

#: The package the wheel ships the repository's ``config/`` folder as (see pyproject.toml).
BUNDLED_PACKAGE = "cave._bundled"
_CHECKOUT_CONFIG = Path(__file__).resolve().parents[2] / "config"


def bundled_path(name: str) -> Path:
    """A file of the bundled ``config/`` folder: package data in a wheel, or the checkout's folder.

    An installed wheel carries ``config/`` as the package :data:`BUNDLED_PACKAGE`; a checkout
    on ``sys.path`` (or an editable install made before that mapping existed) has no such
    package, and then the checkout's own ``config/`` is the bundled folder.
    """
    try:
        root = resources.files(BUNDLED_PACKAGE)
    except ModuleNotFoundError:
        return _CHECKOUT_CONFIG / name
    return Path(str(root.joinpath(name)))


def default_config_path() -> Path:
    """The bundled ``config/walls.yaml`` (the three-wall CAVE)."""
    return bundled_path("walls.yaml")


def demo_log_path() -> Path:
    """The bundled demo tracking log, ``config/demo_tracklog.jsonl``."""
    return bundled_path("demo_tracklog.jsonl")
