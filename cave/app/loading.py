"""Loading an application by name (walls.yaml ``app.name``, ``--app``), and running its callbacks.

:func:`load_application` imports ``package.module:Class`` or ``/path/file.py:Class``;
:func:`with_app` and :func:`configured` apply a command line's ``--app`` and ``--app-option``;
:class:`Callbacks` runs the callbacks of one process, each failure logged once and counted.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from cave.app.api import Application, HighlightViewer
from cave.app.events import AppError


class Callbacks:
    """Runs an application's callbacks for one process: ``run(name, context, *args)`` is False when
    the callback raised; each failing callback is logged once with its traceback (``where`` says
    which process and what keeps going), every failure counted in ``errors``."""

    #: distinct failures (callback, exception type, where it was raised) logged in full per callback
    DISTINCT = 5

    def __init__(self, app: Application, logger: Any, where: str):
        self.app, self.log, self.where = app, logger, where
        self.errors = 0
        self.by_callback: dict[str, int] = {}
        self._said: dict[str, set[tuple[str, str]]] = {}
        self._file = getattr(sys.modules.get(type(app).__module__), "__file__", None)

    def run(self, callback: str, context: Any, *args: Any) -> bool:
        try:
            getattr(self.app, callback)(context, *args)
            return True
        except Exception as exc:
            self.errors += 1
            self.by_callback[callback] = self.by_callback.get(callback, 0) + 1
            said = self._said.setdefault(callback, set())
            key = (type(exc).__name__, raised_at(exc, self._file))
            if key not in said and len(said) < self.DISTINCT:  # each different bug once, not each frame
                said.add(key)
                more = "" if len(said) < self.DISTINCT else f"; further different failures of {callback} are only counted"
                text = str(exc).strip().splitlines()
                self.log.exception("%sapplication %s.%s failed: %s%s (%s, reported once; %s%s)", self.where,
                                   self.app.name, callback, key[0], f": {text[0]}" if text else "", key[1],
                                   "the wall keeps drawing" if self.where else "the CAVE keeps running", more)  # fmt: skip
            return False


def raised_at(exc: BaseException, prefer: str | None = None) -> str:
    """``file:line`` where the exception was raised, for one-line reports: the innermost frame in
    the file ``prefer`` (the application's own) when there is one, else the innermost frame."""
    import traceback

    frames = traceback.extract_tb(exc.__traceback__)
    if not frames:
        return "?"
    own = [f for f in frames if prefer and Path(f.filename) == Path(prefer)]
    last = (own or frames)[-1]
    return f"{Path(last.filename).name}:{last.lineno}"


def load_application(spec: str, options: Mapping[str, Any] | None = None) -> Application:
    """An instance of the application ``spec`` names: ``""`` (the built-in viewer),
    ``"package.module:Class"`` or ``"/path/file.py:Class"``; :class:`AppError` naming what failed."""
    if not spec:
        return HighlightViewer(options)
    target, sep, cls_name = spec.rpartition(":")
    if not sep or not target or not cls_name.isidentifier():
        raise AppError(f"app {spec!r}: expected MODULE:CLASS or FILE.py:CLASS")
    try:
        if target.endswith(".py"):
            path = Path(target)
            if not path.is_file():
                raise AppError(f"app {spec!r}: no file {str(path)!r}")
            folder = str(path.resolve().parent)
            if folder not in sys.path:  # as when the file runs as a script: it may import its neighbours
                sys.path.insert(0, folder)
            name = f"cave_app_{path.stem}_{abs(hash(str(path.resolve()))):x}"
            module_spec = importlib.util.spec_from_file_location(name, path)
            if module_spec is None or module_spec.loader is None:
                raise AppError(f"app {spec!r}: {str(path)!r} cannot be imported")
            module = importlib.util.module_from_spec(module_spec)
            sys.modules[name] = module  # dataclasses and pickling-free introspection need it
            module_spec.loader.exec_module(module)
        else:
            module = importlib.import_module(target)
    except AppError:
        raise
    except Exception as exc:  # the author's module failed to import: say where, in one line
        where = "" if isinstance(exc, SyntaxError) else f" at {raised_at(exc, target if target.endswith('.py') else None)}"
        raise AppError(f"app {spec!r}: importing it failed{where}: {type(exc).__name__}: {exc}") from exc
    cls = getattr(module, cls_name, None)
    if cls is None:
        raise AppError(f"app {spec!r}: {target} has no {cls_name}")
    if not (isinstance(cls, type) and issubclass(cls, Application)):
        raise AppError(f"app {spec!r}: {cls_name} is not a cave.app.Application")
    try:
        app = cls(options)
    except Exception as exc:
        raise AppError(f"app {spec!r}: {cls_name}(options) failed: {type(exc).__name__}: {exc}") from exc
    if not isinstance(app.payload_version, int) or isinstance(app.payload_version, bool):
        raise AppError(f"app {spec!r}: payload_version must be an int")
    return app


def configured(config: Any, spec: str | None, options: Iterable[tuple[str, Any]] = ()) -> tuple[Any, Application]:
    """(``config`` with ``--app spec`` and ``--app-option`` pairs applied, the application it
    names, loaded): what every command does first; :class:`AppError` naming what failed."""
    config = with_app(config, spec, options)
    return config, load_application(config.app.name, config.app.options)


def with_app(config: Any, spec: str | None, options: Iterable[tuple[str, Any]] = ()) -> Any:
    """``config`` running the application ``spec`` (a command line's ``--app``; a ``FILE.py``
    path is read relative to the current folder), checked as walls.yaml's ``app.name`` is, with
    ``options`` (``--app-option KEY=VALUE`` pairs, :func:`tools.options.app_option`) set over
    ``app.options``: the application gets them as it gets walls.yaml's, in ``self.options``
    (every process: ``cave run`` writes them into the run's config)."""
    from dataclasses import replace

    pairs = list(options or ())
    if pairs:
        config = replace(config, app=replace(config.app, options={**config.app.options, **dict(pairs)}))
    if spec is None:
        return config

    target, sep, cls_name = spec.rpartition(":")
    if spec and (not sep or not target or not cls_name.isidentifier()):
        raise AppError(f"--app {spec!r}: expected MODULE:CLASS or FILE.py:CLASS")
    if target.endswith(".py"):
        path = Path(target).resolve()
        if not path.is_file():
            raise AppError(f"--app {spec!r}: no file {str(path)!r}")
        spec = f"{path}:{cls_name}"
    return replace(config, app=replace(config.app, name=spec))
