"""Soak benchmark (issue 10): a 1 kHz tracker into the tracking server and the master, for minutes.

    python benchmarks/bench_soak.py [--minutes 10] [--rate 1000] [--quick]

A DTrack emulator (``python -m tracking.dtrack_emulator``, its own process) sends ``--rate`` datagrams
a second to ``cave track --source dtrack --publish ADDR`` (a subprocess); ``cave master --source
server`` (a subprocess, no walls: the barrier is empty, 60 frames/s) and this script both
subscribe to ADDR. Every minute it prints the resident memory (VmRSS) of the tracking server and
the master, and the head samples received so far. Each datagram carries one head body, so
at the end: head samples lost = datagrams the emulator says it sent - head samples received
here; RSS growth per minute after the first minute (warm-up), target 0.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from cave.wire.protocol import SAMPLE  # noqa: E402
from cluster.sockets import free_port, new_context, sample_subscriber  # noqa: E402


def rss_kib(pid: int) -> int:
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return 0
    m = re.search(r"VmRSS:\s+(\d+) kB", text)
    return int(m.group(1)) if m else 0


def send_paced(port: int, rate: float, seconds: float, result) -> None:
    """Send pre-encoded DTrack datagrams (one second of the demo motion, repeated) at ``rate`` Hz.

    Encoding is done up front so that the pacing, not Python, sets the rate; the datagram count
    goes to ``result.value``. Runs in its own process.
    """
    import socket

    from tracking.dtrack_emulator import demo_frame, encode_datagram, seconds_of_day

    n = max(1, int(rate))
    grams = [encode_datagram(k, seconds_of_day(), *demo_frame(k / rate)) for k in range(n)]
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    period, sent = 1.0 / rate, 0
    start = time.perf_counter()
    while True:
        due = start + sent * period
        now = time.perf_counter()
        if now - start >= seconds:
            break
        if now < due:
            time.sleep(min(0.001, due - now))  # pacing a sender, not synchronising a test
            continue
        sock.sendto(grams[sent % n], ("127.0.0.1", port))
        sent += 1
    sock.close()
    result.value = sent


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=10.0)
    p.add_argument("--rate", type=float, default=1000.0, help="tracker datagrams per second")
    p.add_argument("--quick", action="store_true", help="one minute")
    a = p.parse_args(argv)
    minutes = 1.0 if a.quick else a.minutes
    tmp = Path(tempfile.mkdtemp(prefix="cave-soak-"))
    udp = free_port()
    publish = f"tcp://127.0.0.1:{free_port()}"
    data = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    data["tracking"].update(source="dtrack", udp_port=udp, sensors={"head": 1, "wand": 101})  # DTrack id + 1
    data["cluster"].update(master="tcp://127.0.0.1:*", ready="tcp://127.0.0.1:*")
    config = tmp / "walls.yaml"
    config.write_text(yaml.safe_dump(data))
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    cli = [sys.executable, "-m", "tools.cli"]
    server_log, master_log = (tmp / "track.log").open("w"), (tmp / "master.log").open("w")
    server = subprocess.Popen([*cli, "track", "--config", str(config), "--source", "dtrack", "--port", str(udp),
                               "--publish", publish], cwd=ROOT, env=env, stdout=server_log, stderr=subprocess.STDOUT)  # fmt: skip
    master = subprocess.Popen([*cli, "master", "--config", str(config), "--source", "server", "--port", publish,
                               "--duration", str(minutes * 60 + 5), "--summary", str(tmp / "summary.json")],
                              cwd=ROOT, env=env, stdout=master_log, stderr=subprocess.STDOUT)  # fmt: skip
    ctx = new_context()
    inbox = sample_subscriber(ctx, publish)

    def heads(timeout: float) -> int:
        return sum(1 for r in inbox.drain(timeout) if r.message.kind == SAMPLE and r.message.body.sensor == "head")

    print(f"Soak: {a.rate:.0f} Hz DTrack -> cave track -> cave master, {minutes:g} min (logs in {tmp})")
    print(f"{'minute':>6} {'head samples':>13} {'per s':>7} {'server RSS MiB':>15} {'master RSS MiB':>15}")
    rows = []
    emu = None
    try:
        # the subscriber is connected once the server's first samples reach it: then the emulator starts
        probe = subprocess.Popen([sys.executable, "-m", "tracking.dtrack_emulator", "--port", str(udp), "--rate", "50"],
                                 cwd=ROOT, stdout=subprocess.DEVNULL)  # fmt: skip
        warm = time.monotonic() + 60
        while heads(0.1) == 0 and time.monotonic() < warm:
            pass
        probe.terminate()
        probe.wait(10)
        while heads(0.2):  # what the probe sent
            pass
        import multiprocessing

        count = multiprocessing.Value("q", -1)
        emu = multiprocessing.Process(target=send_paced, args=(udp, a.rate, minutes * 60, count))
        emu.start()
        received = 0
        start = time.monotonic()
        next_report, minute = start, 0
        while emu.is_alive():
            received += heads(0.05)
            now = time.monotonic()
            if now >= next_report:
                row = (minute, received, received / max(1e-9, now - start), rss_kib(server.pid) / 1024,
                       rss_kib(master.pid) / 1024)  # fmt: skip
                rows.append(row)
                print(f"{row[0]:>6} {row[1]:>13} {row[2]:>7.0f} {row[3]:>15.1f} {row[4]:>15.1f}", flush=True)
                minute += 1
                next_report = start + 60 * minute
        tail = time.monotonic() + 2
        while time.monotonic() < tail:  # what is still in flight
            received += heads(0.05)
        emu.join(10)
        sent = int(count.value)
        elapsed = time.monotonic() - start
        rows.append((minute, received, received / elapsed, rss_kib(server.pid) / 1024, rss_kib(master.pid) / 1024))
        print(f"{'end':>6} {received:>13} {rows[-1][2]:>7.0f} {rows[-1][3]:>15.1f} {rows[-1][4]:>15.1f}")
    finally:
        if emu is not None and emu.is_alive():
            emu.terminate()
        inbox.close()
        ctx.term()
        server.terminate()
        server.wait(10)
        if master.poll() is None:
            master.terminate()
        master.wait(60)
        server_log.close()
        master_log.close()
    summary = json.loads((tmp / "summary.json").read_text()) if (tmp / "summary.json").is_file() else {}
    after = rows[1:] if len(rows) > 2 else rows
    span = max(1.0, len(after) - 1)
    growth = [(after[-1][k] - after[0][k]) * 1024 / span for k in (3, 4)]
    print()
    print(f"datagrams sent {sent}, head samples received {received}: lost {sent - received} "
          f"({100 * (sent - received) / max(1, sent):.3f} %)")  # fmt: skip
    print(f"master: {summary.get('frames', '?')} frames, {summary.get('stale_frames', '?')} stale "
          f"(the probe's gap before the soak included), {summary.get('bad_messages', '?')} bad messages")  # fmt: skip
    print(f"RSS growth after the first minute: server {growth[0]:+.0f} KiB/min, master {growth[1]:+.0f} KiB/min "
          "(target 0)")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
