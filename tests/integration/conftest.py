"""Fixtures the integration tests share (the EGL ``ctx`` and the Xvfb ``display`` are in tests/conftest.py)."""

from __future__ import annotations

import pytest

from tests.integration.helpers import Proc


@pytest.fixture
def procs():
    """``procs(*args)`` starts a ``cave`` subprocess (:class:`Proc`); every one is killed at the end."""
    started: list[Proc] = []

    def start(*args):
        p = Proc(*args)
        started.append(p)
        return p

    yield start
    for p in started:
        p.kill()
