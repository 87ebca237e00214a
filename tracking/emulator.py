"""A FASTRAK / IS-900 / Flock of Birds emulator on a pseudo-terminal, for tests and dry runs.

    python -m tracking.emulator [--protocol fastrak|isense|flock] [--link /tmp/ttyFASTRAK]

prints the pseudo-terminal's path (and keeps a symlink to it) and behaves like the device: it
answers the initialisation commands the driver sends (``c``/``C``, ``O``, ``f``/``F``,
``u``/``U``, ``P``, ``MT``/``MZ``; Flock ``]``/``Y``, ``@``, ``B``, ``P``, ``0xF0+a``) and streams
records of the demo motion (:mod:`tracking.demo`) at the device's rate.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import select
import threading
import time
import tty

from tracking.fastrak import CM, INCH, FastrakFormat, encode_fastrak
from tracking.flock import POSITION_ANGLES, POSITION_QUATERNION, FlockFormat, encode_flock
from tracking.records import Record
from tracking.serial_protocols import PROTOCOLS


def demo_motion(t: float) -> dict[int, Record]:
    from tracking.demo import truth

    poses = truth(t % 30.0)
    head, wand = poses["head"], poses["wand"]
    return {
        1: Record(1, head.pos, head.quat, device_time=t),
        2: Record(2, wand.pos, wand.quat, wand.buttons, (0.0, 0.0), device_time=t),
    }


class Emulator:
    """A device on the master side of a pty; the driver opens :attr:`path`."""

    def __init__(
        self, protocol: str = "fastrak", rate: float = 120.0, motion=demo_motion, clock=time.monotonic
    ):
        self.protocol, self.rate, self.motion, self.clock = protocol, rate, motion, clock
        self.master, slave = os.openpty()
        tty.setraw(slave)
        self.path = os.ttyname(slave)
        self._slave = slave
        self.continuous = False
        self.binary = False  # FASTRAK starts in ASCII
        self.unit_m = INCH  # ... and in inches
        self.items: dict[int, tuple[int, ...]] = {}
        self.flock_mode = POSITION_ANGLES
        self.flock_group = False
        self.zero_time = self.clock()
        self.commands = bytearray()  # everything received, for tests
        self.sent_records = 0
        self.silent = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"{protocol}-emulator", daemon=True)
        self._thread.start()

    # -------------------------------------------------------------------------- formats
    def fastrak_format(self, station: int) -> FastrakFormat:
        items = self.items.get(station, (2, 4, 1))
        return FastrakFormat(
            items=items, binary=self.binary, stations=frozenset({station}), unit_m=self.unit_m
        )

    def flock_format(self) -> FlockFormat:
        return FlockFormat(mode=self.flock_mode, group=self.flock_group)

    def records(self) -> bytes:
        t = self.clock() - self.zero_time
        out = bytearray()
        for station, r in sorted(self.motion(t).items()):
            if self.protocol == "flock" and not self.flock_group and station != 1:
                continue
            if self.protocol == "flock":
                out += encode_flock(r, self.flock_format())
            else:
                out += encode_fastrak(r, self.fastrak_format(station))
        self.sent_records += 1
        return bytes(out)

    # -------------------------------------------------------------------------- commands
    def _handle(self, buf: bytearray) -> None:
        while buf:
            c = buf[0]
            if self.protocol == "flock":
                if c == ord("P") and len(buf) >= 2:
                    need = {0x03: 4, 0x23: 3, 0x32: 3}.get(buf[1], 2)
                    if len(buf) < need:
                        return
                    if buf[1] == 0x23:
                        self.flock_group = buf[2] == 1
                    del buf[:need]
                    continue
                if c == ord("P"):
                    return
                if c == ord("]"):
                    self.flock_mode = POSITION_QUATERNION
                elif c == ord("Y"):
                    self.flock_mode = POSITION_ANGLES
                elif c == ord("@"):
                    self.continuous = True
                elif c == ord("B"):
                    self.continuous = False
                    self._write(self.records())
                del buf[:1]
                continue
            if c in (ord("O"), ord("M")):
                end = buf.find(b"\r")
                if end < 0:
                    return
                text = bytes(buf[1:end]).decode("ascii", "replace")
                if c == ord("O"):
                    parts = [p for p in text.split(",") if p.strip()]
                    with contextlib.suppress(ValueError):
                        self.items[int(parts[0], 16)] = tuple(int(p) for p in parts[1:])
                elif text == "Z":
                    self.zero_time = self.clock()
                del buf[: end + 1]
                continue
            if c == ord("c"):
                self.continuous = False
            elif c == ord("C"):
                self.continuous = True
            elif c == ord("f"):
                self.binary = True
            elif c == ord("F"):
                self.binary = False
            elif c == ord("u"):
                self.unit_m = CM
            elif c == ord("U"):
                self.unit_m = INCH
            elif c == ord("P"):
                self._write(self.records())
            elif c == 0x19:  # ^Y: re-initialise to factory state
                self.continuous, self.binary, self.unit_m, self.items = False, False, INCH, {}
            del buf[:1]

    def _write(self, data: bytes) -> None:
        if self.silent or self.master < 0:
            return
        with contextlib.suppress(OSError):
            os.write(self.master, data)

    def _run(self) -> None:
        pending = bytearray()
        next_due = self.clock()
        while not self._stop.is_set():
            timeout = max(0.0, next_due - self.clock()) if self.continuous else 0.02
            try:
                ready, _, _ = select.select([self.master], [], [], timeout)
            except (OSError, ValueError):
                return
            if ready:
                try:
                    data = os.read(self.master, 4096)
                except OSError:
                    data = b""
                self.commands += data
                pending += data
                self._handle(pending)
            if self.continuous and self.clock() >= next_due:
                self._write(self.records())
                next_due = max(next_due + 1.0 / self.rate, self.clock() - 0.05)
            elif not self.continuous:
                next_due = self.clock()

    def close(self) -> None:
        """Stop and close the pty: to the driver the port disappears."""
        self._stop.set()
        self._thread.join(timeout=2)
        for fd in (self.master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)
        self.master = -1


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Emulate a tracker on a pseudo-terminal.")
    p.add_argument("--protocol", choices=tuple(PROTOCOLS), default="fastrak")
    p.add_argument("--rate", type=float, default=120.0)
    p.add_argument("--link", help="also make this symlink to the pty")
    a = p.parse_args(argv)
    emu = Emulator(a.protocol, a.rate)
    if a.link:
        if os.path.lexists(a.link):
            os.unlink(a.link)
        os.symlink(emu.path, a.link)
    print(emu.path, flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        emu.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
