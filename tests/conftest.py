"""Shared fixtures: paths to the bundled config and to ../shared/data test meshes; the GL context."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

from tests.timing import SLOWNESS, scaled

ROOT = Path(__file__).resolve().parent.parent
# The suite starts hundreds of `cave` processes: let them keep the project's compiled bytecode
# (__pycache__, git-ignored) instead of compiling every module again in each one.
os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
SHARED_DATA = ROOT.parent / "shared" / "data"


def pytest_report_header(config) -> str:
    return f"machine slowness factor {SLOWNESS:.2f} (tests/timing.py; every deadline is scaled by it)"


def pytest_collection_modifyitems(config, items) -> None:
    """pytest-timeout's limit (``timeout`` in pyproject.toml, or a test's own mark) scaled by
    the machine's slowness: it catches a hung test, and a slow machine is not a hung test."""
    base = float(config.getini("timeout") or 0)
    for item in items:
        mark = item.get_closest_marker("timeout")
        seconds = float(mark.args[0]) if mark and mark.args else base
        if seconds > 0:
            item.add_marker(pytest.mark.timeout(scaled(seconds)), append=False)


@pytest.fixture
def default_config_path() -> Path:
    return ROOT / "config" / "walls.yaml"


def shared_mesh(name: str) -> Path:
    """A test mesh from ../shared/data, read by path (never copied into the project)."""
    path = SHARED_DATA / name
    if not path.is_file():
        pytest.skip(f"test mesh {path} is not present beside this checkout")
    return path


@pytest.fixture(scope="module")
def _module_gl_context():
    """A headless OpenGL 3.3 context through EGL, one per test module; skips only without EGL."""
    moderngl = pytest.importorskip("moderngl")
    try:
        c = moderngl.create_standalone_context(backend="egl", require=330)
    except Exception as exc:  # no EGL on this machine: the only reason to skip
        pytest.skip(f"no headless OpenGL through EGL: {exc}")
    assert c.error == "GL_NO_ERROR"
    yield c
    c.mglo.__enter__()  # current again (see ctx) before its errors are read
    assert c.error == "GL_NO_ERROR"
    c.release()


@pytest.fixture
def ctx(_module_gl_context):
    """The module's GL context, made current for this test: a test that ran a tool in process
    (``cave render``, ``cave pattern``) had that tool's own context made current and released,
    and GL calls go to the current context (they failed with GL_INVALID_OPERATION)."""
    _module_gl_context.mglo.__enter__()
    return _module_gl_context


@pytest.fixture(scope="module")
def display():
    """A virtual X server (Xvfb) for window tests: its DISPLAY value, e.g. ":99"."""
    if shutil.which("Xvfb") is None:
        pytest.skip("Xvfb is not installed")
    read, write = os.pipe()
    # -noreset: a server that resets when its last client leaves refuses the next ones meanwhile
    # ("X11: Failed to open display" for one of three walls that connect as two others leave)
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "1280x480x24", "-nolisten", "tcp", "-noreset"],
                            pass_fds=(write,), stderr=subprocess.DEVNULL)  # fmt: skip
    os.close(write)
    with os.fdopen(read) as f:
        number = f.readline().strip()  # Xvfb writes its display number once it accepts clients
    yield f":{number}"
    proc.terminate()
    proc.wait(10)
