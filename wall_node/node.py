"""The wall node's loop: FRAME in -> compute and draw -> READY out -> present on SWAP.

* Every FRAME carries the full state, so a wall that starts late or restarts draws correct
  frames from the first FRAME it receives; when several FRAMEs wait (a slow wall), only the
  newest is drawn (the others are stale: conflation by the reader).
* SWAP N presents frame N only if N is the frame this wall drew; any other SWAP is ignored.
* No FRAME for ``master_timeout_s`` of listening: the wall shows "waiting for the master" and
  repeats HELLO every second (the time the wall spent drawing or presenting its own frame is not
  the master's silence: it counts from the FRAME's arrival or the end of that work, the later), so a restarted master finds it; it recovers with the next FRAME. While waiting
  it rebuilds its sockets every ``reconnect_s``: libzmq ends a connection for good after a
  handshake error (a rogue or misconfigured peer on the master's address), so a wall that only
  waited could never see the real master again.
* A malformed message is logged at WARNING with a counter and dropped; the wall keeps running.
* Timing: each READY carries when its FRAME arrived and when the wall's last swap returned (and
  the GL's completion of that frame, where the renderer times it), on the wall's own clock: the
  master maps them onto its clock (``master.timing``). The SWAP's stats block and the wall's own
  frame rate feed the statistics overlay (:mod:`wall_node.overlay`), when the renderer has one.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable

from cave.config import Config
from cave.wire.protocol import (
    BYE,
    FRAME,
    HELLO_RECEIVING,
    READY_KEPT_FRUSTUM,
    SESSION_OVER,
    SWAP,
    Bye,
    Frame,
    Hello,
    Message,
    Ready,
)
from cluster.sockets import WallLink
from wall_node.app_host import WallAppHost
from wall_node.compute import entries_digest
from wall_node.local import LocalWall
from wall_node.overlay import OverlayFeed
from wall_node.renderer import Renderer

log = logging.getLogger("cave.wall")
PROGRESS_EVERY = 60  # log progress every this many presented frames


class WallNode:
    def __init__(
        self,
        config: Config,
        name: str,
        connect: Callable[[], WallLink],
        renderer: Renderer,
        clock: Callable[[], float] = time.monotonic,
        master_timeout_s: float = 1.0,
        exit_on_bye: bool = False,
        reconnect_s: float = 3.0,
        scene=None,
        presented_log: str | None = None,
        presented_header: dict | None = None,
        app_host: WallAppHost | None = None,
        local: LocalWall | None = None,
    ):
        """``connect()`` returns a new :class:`cluster.sockets.WallLink` connected to the master.

        ``presented_header``: written as the first record of ``presented_log`` (it has no
        ``frame`` key, so readers of presented frames skip it). ``local``: the wall's stack
        already assembled (:meth:`wall_node.local.LocalWall.build`, its renderer ``renderer``);
        default: assembled here around ``renderer``, ``scene`` and ``app_host``.
        """
        self.config, self.name, self.renderer, self.clock = config, name, renderer, clock
        self.connect, self.reconnect_s = connect, reconnect_s
        self.link = connect()
        self.connected_at = clock()
        self.wall = config.wall(name)
        # computer, renderer and the application's wall side (cave.app: its frame callback here,
        # its drawing in the renderer) over one scene: assembled as for every wall (wall_node.local)
        self.local = local if local is not None else LocalWall(config, self.wall, renderer, scene, app_host)
        self.computer = self.local.computer
        app = self.local.app
        assert app is not None  # LocalWall makes one unless told with_app=False
        self.app: WallAppHost = app
        self.master_timeout_s, self.exit_on_bye = master_timeout_s, exit_on_bye
        self.drawn: int | None = None
        self.last_frame_at = -1e9
        self.worked_until = clock()  # when the wall last finished drawing or presenting (its own time)
        self.last_hello = -1e9
        self.bad_messages = 0
        self.stale_frames = 0
        self.presented = 0
        self.state = "starting"
        self.last_message_at = -1e9  # when the subscription last delivered anything
        self.seen_master = False  # whether any message of a master has arrived yet
        self._log = open(presented_log, "w", encoding="utf-8") if presented_log else None  # noqa: SIM115
        if presented_header:
            self._note({k: v for k, v in presented_header.items() if k != "frame"})
        self._rendered_t = 0.0
        self._latency = 0.0
        self._swapped: tuple[int, float] | None = None  # (frame, when its swap returned), for the next READY
        self.overlay = OverlayFeed(name)

    def _send(self, body, frame: int = 0, flags: int = 0) -> None:
        self.link.out.send(Message(body, frame=frame, send_time=self.clock(), flags=flags))

    def _reconnect(self) -> None:
        self.link.close()
        self.link = self.connect()
        self.connected_at = self.clock()
        log.debug("wall %s: sockets rebuilt while waiting", self.name)

    def _note(self, row: dict) -> None:
        if self._log:
            self._log.write(json.dumps(row) + "\n")
            self._log.flush()

    @property
    def receiving(self) -> bool:
        """Whether the master's messages reached this wall within the last second."""
        return self.clock() - self.last_message_at < 1.0

    def hello(self) -> None:
        self._send(Hello(self.name), flags=HELLO_RECEIVING if self.receiving else 0)
        self.last_hello = self.clock()

    def _frame(self, m: Message, received: float) -> None:
        assert isinstance(m.body, Frame)  # poll passes FRAME messages only
        started = self.clock()
        wf = self.computer.compute(m.frame, m.body, defer=True)  # classified after each main pass (compute.py)
        self.app.receive(m.frame, m.body)  # the application's state and events, before its eyes are drawn
        wf.received_t, wf.sent_t = received, m.send_time
        if hasattr(self.renderer, "overlay_stats"):  # the statistics overlay's figures (GL renderers)
            age = (m.send_time - m.body.sample_time) * 1e3 if m.body.head_valid else None
            self.renderer.overlay_stats = self.overlay.stats(m.frame, age)
        self.renderer.render(wf)
        self._rendered_t, self._latency = self.clock(), received - m.send_time
        ms = (self.clock() - started) * 1e3
        self.drawn = m.frame
        flags = READY_KEPT_FRUSTUM if wf.kept_frustum else 0
        entries = wf.entries  # (each classification's digest computed once)
        swap_frame, swap_t = self._swapped if self._swapped is not None else (0, None)
        completed = getattr(self.renderer, "completed_at", None)
        gpu_t = completed(swap_frame) if completed is not None and swap_t is not None else None
        self._swapped = None
        ready = Ready(self.name, entries_digest(entries), ms, entries, received, swap_frame, swap_t, gpu_t)
        self._send(ready, frame=m.frame, flags=flags)

    def poll(self, timeout: float) -> bool:
        """Handle what arrives within ``timeout`` s; False when the session is over."""
        now = self.clock()
        silent = now - max(self.last_frame_at, self.worked_until)  # listening, not drawing
        if silent > self.master_timeout_s:
            if self.state != "waiting":
                # before any master was seen this is the normal start-up wait, not a problem
                level = logging.WARNING if self.seen_master else logging.INFO
                log.log(level, "wall %s: no FRAME for %.1f s; waiting for the master at %s", self.name,
                        self.master_timeout_s, self.config.cluster.master)  # fmt: skip
            if self.state != "waiting":
                self._note({"waiting": f"waiting for the master at {self.config.cluster.master}", "t": now})
            self.state = "waiting"
            self.renderer.waiting(f"waiting for the master at {self.config.cluster.master}")
            if now - self.connected_at >= self.reconnect_s and silent >= self.reconnect_s:
                self._reconnect()
            if now - self.last_hello >= 1.0:
                self.hello()
        bad_before = self.link.inbox.bad
        batch = [r.message for r in self.link.inbox.drain(timeout)]
        self.bad_messages += self.link.inbox.bad - bad_before
        if not batch:
            return True
        received = self.clock()
        self.seen_master = True
        fresh = not self.receiving
        self.last_message_at = received
        if fresh:
            self.hello()  # receiving (again): now the master may count on this wall
        last_frame = max((k for k, m in enumerate(batch) if m.kind == FRAME), default=-1)
        worked = False
        for k, m in enumerate(batch):
            if m.kind == FRAME and isinstance(m.body, Frame):
                self.last_frame_at = self.clock()
                if self.state != "running":
                    log.info("wall %s: drawing from frame %d", self.name, m.frame)
                    self.state = "running"
                if k < last_frame:
                    self.stale_frames += 1
                    self.app.skipped(m.frame, m.body)  # its events still reach the application
                    continue
                worked = True
                try:
                    self._frame(m, received)
                except ValueError as exc:  # a FRAME that does not fit this wall's scene
                    self.bad_messages += 1
                    log.warning("wall %s: FRAME %d ignored: %s", self.name, m.frame, exc)
            elif m.kind == SWAP:
                if m.frame == self.drawn:
                    worked = True
                    self.renderer.present(m.frame)
                    swapped = self.clock()
                    self._swapped = (m.frame, swapped)
                    self.overlay.swapped(swapped, getattr(m.body, "stats", None))
                    self.presented += 1
                    lock = getattr(self.renderer, "swap_lock", None)  # GL: hardware or software swap lock
                    self._note({"frame": m.frame, "t": swapped, "rendered_t": self._rendered_t,
                                "frame_latency_s": self._latency, **(lock.stats() if lock and self._log else {})})  # fmt: skip
                    self.drawn = None
                    if self.presented % PROGRESS_EVERY == 0:
                        log.info(
                            "wall %s: presented %d frames (frame %d)", self.name, self.presented, m.frame
                        )
            elif m.kind == BYE and isinstance(m.body, Bye) and m.flags & SESSION_OVER and self.exit_on_bye:
                log.info("wall %s: the master ended the session", self.name)
                return False
        if worked:
            self.worked_until = self.clock()
        return True

    def warm_up(self) -> None:
        """Draw one frame of the scene's start pose before joining, off the record.

        Shader compilation and the first upload happen here (on software GL they take longer than
        a barrier timeout), not in the first frame the master waits for.
        """
        from cave.frame.scene import SceneState
        from cave.wire.protocol import ObjectState

        v = self.config.viewer
        objects = tuple(
            ObjectState(tuple(o.model.ravel().tolist())) for o in SceneState(self.config.scene).objects
        )
        half = v.eye_separation / 2
        frame = Frame(
            0.0, (0.0, 1.65, 0.3), (0.0, 0.0, 0.0, 1.0), (-half, 1.6, 0.3), (half, 1.6, 0.3), objects=objects
        )
        self.renderer.render(self.computer.compute(-1, frame))

    def run(self, max_frames: int | None = None, should_stop=lambda: False) -> int:
        self.warm_up()
        self.hello()
        while not should_stop():
            if max_frames is not None and self.presented >= max_frames:
                break
            if not self.poll(0.1):
                break
        self._send(Bye(self.name))
        if self._log:
            a = self.app
            self._note({"app": a.app.name, "app_errors": a.errors, "app_errors_by_callback": a.callbacks.by_callback,
                        "app_ignored_payloads": a.ignored_payloads})  # fmt: skip
            self._log.close()
        return 0
