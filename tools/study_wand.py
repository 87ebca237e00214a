"""Answers of ``cave study run --answer-with wand``: the wand's buttons and joystick.

After a condition's showing the runner calls :meth:`WandAnswers.begin`, which subscribes to a
tracking server's SAMPLE messages (:func:`cluster.sockets.sample_subscriber` through
:class:`tracking.sources.ServerSource`): the one at ``--wand-from ADDR`` when given (a
tracking server that runs on its own, for the whole session), else a ``cave track`` the runner
starts for the asking (:class:`AskingServer`, with the showing's run config: the configured
tracker with ``--live``, else the replayed log; it stops at :meth:`WandAnswers.end`). The
showing's own tracking server is gone by then (the cluster ends with its showing), and the
tracker can have one reader at a time (a serial port, DTrack's UDP port).

:meth:`WandAnswers.ask` turns the wand samples into one answer (:mod:`cave.study.answering`: press
edges, joystick steps with a dead zone), printing the question, how to answer it and every
change of the selection to the terminal and to ``logs/answering.log`` of the showing. With
``answer_timeout_s`` a question not answered in time gives None: nothing is recorded and the
runner goes on with the next question (a later run of the same command asks it again).
Samples are taken in the order they came; those after an answer belong to the next question.
A tracking server that ends while a question waits (a replayed log that ran out) is an error
naming it.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any, Protocol

from cave.geometry.samples import TrackerSample
from cave.study import Question, StudyError, Trial
from cave.study.answering import AnswerButtons, WandAnswering
from cluster.sockets import free_port
from tools.launch import ChildPlan
from tools.supervise import Child, exit_line
from tracking.sources import ServerSource

log = logging.getLogger("cave.study")
#: how long one wait for samples lasts (s): the timeout and a server's end are checked this often
POLL_S = 0.05


class SampleFeed(Protocol):
    def read(self, timeout: float) -> list[TrackerSample]: ...

    def ended(self) -> str | None: ...  # why no more samples will come, or None

    def close(self) -> None: ...


class SubscribedFeed:
    """SAMPLE messages of the tracking server at ``address`` (a SUB; ZeroMQ connects when it
    is up); ``child`` is that server when the runner started it (stopped by :meth:`close`)."""

    def __init__(self, address: str, context: Any, child: Child | None = None, silent_warn_s: float = 3.0):
        self.address, self.child = address, child
        self.source = ServerSource(address, context, silent_warn_s)

    def read(self, timeout: float) -> list[TrackerSample]:
        return self.source.read(timeout)

    def ended(self) -> str | None:
        if self.child is None:
            return None
        rc = self.child.poll()
        if rc is None:
            return None
        why = exit_line(self.child.name, rc, self.child.plan.log_path, " while a question waited for the wand")
        return why + ("; a replayed log ran out? answer with --live or --wand-from ADDR" if rc == 0 else "")

    def close(self) -> None:
        self.source.close()
        if self.child is not None:
            self.child.stop()


class AskingServer:
    """Opens the feed of one asking phase: ``--wand-from`` or a ``cave track`` of its own."""

    def __init__(self, wand_from: str | None, live: bool, context: Any):
        self.wand_from, self.live, self.context = wand_from, live, context

    def __call__(self, config_path: Path, replay_log: str, logs: Path) -> SubscribedFeed:
        if self.wand_from:
            return SubscribedFeed(self.wand_from, self.context)
        address = f"tcp://127.0.0.1:{free_port()}"
        argv: tuple[str, ...] = ("track", "--config", str(config_path), "--publish", address)
        if not self.live:
            argv += ("--source", "replay", "--log", replay_log)
        child = Child(ChildPlan("tracking server (answers)", argv, logs / "track_answers.log"))
        child.start(dict(os.environ))
        return SubscribedFeed(address, self.context, child)


class WandAnswers:
    """``ask`` answers from the wand; ``begin``/``end`` bracket the questions of one showing."""

    def __init__(self, open_feed: Callable[[Path, str, Path], SampleFeed], buttons: AnswerButtons | None = None,
                 timeout_s: float | None = None, out: IO[str] | None = None,
                 clock: Callable[[], float] = time.monotonic):  # fmt: skip
        self.open_feed, self.buttons, self.timeout_s = open_feed, buttons or AnswerButtons(), timeout_s
        self.out, self.clock = out, clock
        self.feed: SampleFeed | None = None
        self.pending: deque[TrackerSample] = deque()
        self.answering = WandAnswering(self.buttons)
        self.logfile: IO[str] | None = None

    def begin(self, config_path: Path, replay_log: str, logs: Path) -> None:
        self.end()
        logs.mkdir(parents=True, exist_ok=True)
        self.feed = self.open_feed(config_path, replay_log, logs)
        self.pending.clear()
        self.answering = WandAnswering(self.buttons)  # a new subscription: a new baseline
        self.logfile = (logs / "answering.log").open("a", encoding="utf-8")

    def end(self) -> None:
        if self.feed is not None:
            self.feed.close()
            self.feed = None
        if self.logfile is not None:
            self.logfile.close()
            self.logfile = None

    def say(self, text: str) -> None:
        print(text, file=self.out or sys.stdout, flush=True)
        if self.logfile is not None:
            self.logfile.write(f"{time.time():.3f} {text}\n")
            self.logfile.flush()

    def ask(self, trial: Trial, question: Question) -> bool | int | None:
        if self.feed is None:
            raise StudyError(["wand answers: no tracking server subscribed (begin was not called)"])
        a, scale = self.answering, question.scale
        a.start(scale.kind, scale.lo, scale.hi)
        self.say(f"[{trial.condition} #{trial.repetition}] {question.text} ({scale.hint()}; {a.hint()})")
        if a.kind == "score":
            self.say(f"  selection: {a.selection_text()}")
        deadline = None if self.timeout_s is None else self.clock() + self.timeout_s
        while True:
            while self.pending:
                u = a.feed(self.pending.popleft())
                if u.ignored:
                    self.say(f"  ignored: {u.ignored}")
                if u.moved:
                    self.say(f"  selection: {a.selection_text()}")
                if u.answer is not None:
                    shown = ("yes" if u.answer else "no") if isinstance(u.answer, bool) else str(u.answer)
                    self.say(f"  answer: {shown}")
                    return u.answer
            now = self.clock()
            if deadline is not None and now >= deadline:
                self.say(f"  no answer within {self.timeout_s:g} s: nothing recorded, going on")
                return None
            wait = POLL_S if deadline is None else max(0.0, min(POLL_S, deadline - now))
            got = self.feed.read(wait)
            if not got:
                why = self.feed.ended()
                if why:
                    raise StudyError([f"wand answers: {why}"])
            self.pending.extend(got)
