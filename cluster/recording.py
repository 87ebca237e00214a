"""Record a whole session: the master's outbox and inbox, wrapped, write what they carry.

``RecordingOutbox(outbox, writer)`` stands where the master's :class:`cluster.sockets.Outbox`
stood: each message is encoded once, the same bytes are sent and written to the session file
(:class:`cave.wire.session.SessionWriter`), so the file holds exactly what the walls were sent:
FRAMEs (with the extension block: navigation, viewers, application payload), SWAPs, the
HELLO heartbeat and the closing BYE. :func:`send_bytes` sends bytes already encoded (``cave replay``). ``RecordingInbox(inbox, writer)`` stands for the master's
:class:`cluster.inbox.Inbox` and writes every message it hands out (HELLO, READY, BYE from the
walls) re-encoded, marked incoming; a replay compares its walls' READY digests with them.

A session file that cannot be written (disk full, the file's folder gone) never stops the CAVE:
the first failure is logged as one error line, recording stops, and ``failed`` says why; what
was written until then stays readable. Messages are recorded whether or not a peer took them
(a PUB socket drops silently for absent walls): the file is what the master published.
"""

from __future__ import annotations

import logging
from typing import Any

import zmq

from cave.wire.protocol import Message, encode
from cave.wire.session import SessionWriter
from cluster.inbox import Inbox, Received
from cluster.sockets import Outbox

log = logging.getLogger("cave.cluster")


def send_bytes(outbox: Outbox, data: bytes) -> bool:
    """Send already encoded bytes on an outbox's socket, as :meth:`Outbox.send` sends (never
    blocks; a full queue drops and counts); a replay sends recorded messages with it."""
    try:
        outbox.sock.send(data, zmq.NOBLOCK)
    except zmq.Again:
        outbox.dropped += 1  # no peer (IMMEDIATE) or its queue is full: the message is only useful now
        return False
    return True


class _Recorder:
    """The writer shared by the outbox and the inbox; stops for good at the first error."""

    def __init__(self, writer: SessionWriter):
        self.writer = writer
        self.failed: str | None = None

    def write(self, data: bytes, incoming: bool = False) -> None:
        if self.failed is not None:
            return
        try:
            self.writer.write(data, incoming)
        except (OSError, ValueError) as exc:  # ValueError: the file was closed under us
            self.failed = f"{self.writer.path}: {getattr(exc, 'strerror', None) or exc}"
            log.error("session recording stopped after %d messages: %s", self.writer.count, self.failed)


class RecordingOutbox:
    """An :class:`Outbox` that also writes every message it sends to a session file."""

    def __init__(self, outbox: Outbox, writer: SessionWriter | _Recorder):
        self.outbox = outbox
        self.recorder = writer if isinstance(writer, _Recorder) else _Recorder(writer)

    @property
    def dropped(self) -> int:
        return self.outbox.dropped

    @property
    def failed(self) -> str | None:
        return self.recorder.failed

    def send(self, message: Message) -> bool:
        data = encode(message)
        self.recorder.write(data)
        return send_bytes(self.outbox, data)

    def send_last(self, message: Message, linger_s: float = 0.5) -> None:
        data = encode(message)
        self.recorder.write(data)
        try:
            self.outbox.sock.setsockopt(zmq.LINGER, int(linger_s * 1000))
            self.outbox.sock.send(data, zmq.NOBLOCK)
        except zmq.ZMQError:
            pass

    def close(self) -> None:
        self.outbox.close()


class RecordingInbox:
    """An :class:`Inbox` whose every handed-out message is also written (marked incoming)."""

    def __init__(self, inbox: Inbox, writer: SessionWriter | _Recorder):
        self.inbox = inbox
        self.recorder = writer if isinstance(writer, _Recorder) else _Recorder(writer)

    def drain(self, timeout: float = 0.0, **kw: Any) -> list[Received]:
        got = self.inbox.drain(timeout, **kw)
        for r in got:
            self.recorder.write(encode(r.message), incoming=True)
        return got

    def __getattr__(self, name: str) -> Any:  # bad, sock, label, close, ...: the inbox's own
        return getattr(self.inbox, name)


def record_link(link: Any, writer: SessionWriter) -> _Recorder:
    """Wrap a :class:`cluster.sockets.MasterLink`'s ``out`` and ``inbox`` so both record into
    ``writer``; returns the recorder (its ``failed`` says whether recording stopped, and why)."""
    recorder = _Recorder(writer)
    link.out = RecordingOutbox(link.out, recorder)
    link.inbox = RecordingInbox(link.inbox, recorder)
    return recorder
