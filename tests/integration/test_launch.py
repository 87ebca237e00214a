"""``cave launch`` over real SSH: an ``sshd`` on 127.0.0.1 started by the test, three "hosts".

The test makes a throwaway host key and user key in ``tmp_path``, an authorized_keys file for
the user running the tests (root in CI), an ``sshd`` on a free loopback port (``StrictModes no``:
the keys live in a temporary folder) and an ssh config in which ``h1``, ``h2`` and ``h3`` are
aliases of 127.0.0.1 on that port, with the host key pinned (``StrictHostKeyChecking yes``).
Every wait is on an output line with a deadline; nothing sleeps.
"""

from __future__ import annotations

import getpass
import os
import queue
import re
import select
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

from tests.integration.helpers import Proc, alive, cave, cluster_config, free_port
from tests.timing import scaled

SSHD = shutil.which("sshd") or next((p for p in ("/usr/sbin/sshd", "/usr/bin/sshd") if Path(p).is_file()), None)
HOSTS = ("h1", "h2", "h3")

pytestmark = pytest.mark.skipif(
    SSHD is None or shutil.which("ssh") is None or shutil.which("ssh-keygen") is None,
    reason="OpenSSH is not installed (Debian: apt-get install openssh-server openssh-client)",
)


class Sshd:
    """An ``sshd -D -e`` on 127.0.0.1 whose log lines can be awaited."""

    def __init__(self, tmp: Path):
        tmp.mkdir()
        keygen = ["ssh-keygen", "-q", "-t", "ed25519", "-N", ""]
        subprocess.run([*keygen, "-f", str(tmp / "host_key")], check=True, timeout=scaled(30))
        subprocess.run([*keygen, "-f", str(tmp / "id")], check=True, timeout=scaled(30))
        (tmp / "authorized_keys").write_text((tmp / "id.pub").read_text())
        self.port = free_port()
        (tmp / "sshd_config").write_text(
            f"Port {self.port}\nListenAddress 127.0.0.1\nHostKey {tmp / 'host_key'}\n"
            f"AuthorizedKeysFile {tmp / 'authorized_keys'}\nPidFile {tmp / 'sshd.pid'}\nStrictModes no\n"
            "PubkeyAuthentication yes\nPasswordAuthentication no\nKbdInteractiveAuthentication no\n"
            "PermitRootLogin prohibit-password\nUsePAM no\nMaxStartups 30:30:60\n"
        )  # fmt: skip
        (tmp / "known_hosts").write_text(f"[127.0.0.1]:{self.port} {(tmp / 'host_key.pub').read_text()}")
        self.config = tmp / "ssh_config"
        self.config.write_text(
            f"Host {' '.join(HOSTS)}\n  HostName 127.0.0.1\n  Port {self.port}\n  User {getpass.getuser()}\n"
            f"  IdentityFile {tmp / 'id'}\n  IdentitiesOnly yes\n  UserKnownHostsFile {tmp / 'known_hosts'}\n"
            "  StrictHostKeyChecking yes\n"
            # an alias nothing listens on (the port of the sshd's own host key file is no port)
            f"Host dead\n  HostName 127.0.0.1\n  Port {free_port()}\n  User {getpass.getuser()}\n"
            f"  IdentityFile {tmp / 'id'}\n  IdentitiesOnly yes\n  UserKnownHostsFile {tmp / 'known_hosts'}\n"
        )  # fmt: skip
        Path("/run/sshd").mkdir(parents=True, exist_ok=True)  # sshd's privilege separation folder
        self.p = subprocess.Popen([SSHD, "-D", "-e", "-f", str(tmp / "sshd_config")], stdin=subprocess.DEVNULL,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)  # fmt: skip
        self.lines: list[str] = []
        self._q: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()
        self.expect(rf"Server listening on 127\.0\.0\.1 port {self.port}", 30)

    def _pump(self) -> None:
        assert self.p.stderr is not None
        for line in self.p.stderr:
            self._q.put(line.rstrip("\n"))
        self._q.put(None)

    def expect(self, pattern: str, timeout: float) -> str:
        deadline = time.monotonic() + scaled(timeout)
        while (left := deadline - time.monotonic()) > 0:
            try:
                line = self._q.get(timeout=left)
            except queue.Empty:
                break
            if line is None:
                raise AssertionError(f"sshd exited ({self.p.wait()}):\n" + "\n".join(self.lines))
            self.lines.append(line)
            if re.search(pattern, line):
                return line
        raise AssertionError(f"sshd: no line matching {pattern!r} in {timeout} s:\n" + "\n".join(self.lines))

    def stop(self) -> None:
        self.p.terminate()
        self.p.wait(scaled(10))


@pytest.fixture
def sshd(tmp_path):
    server = Sshd(tmp_path / "ssh")
    yield server
    server.stop()


@pytest.fixture
def launches():
    started: list[Proc] = []

    def start(*args: str) -> Proc:
        p = Proc("launch", *args)
        started.append(p)
        return p

    yield start
    for p in started:  # a failed test still stops its nodes: Ctrl-C first, then kill
        if p.p.poll() is None:
            p.p.send_signal(signal.SIGINT)
            try:
                p.p.wait(scaled(40))
            except subprocess.TimeoutExpired:
                p.kill()


def three_host_config(tmp_path: Path) -> Path:
    path = cluster_config(tmp_path)
    data = yaml.safe_load(path.read_text())
    for wall, host in zip(data["walls"], HOSTS, strict=True):
        wall["host"] = host
    path.write_text(yaml.safe_dump(data))
    return path


def common(sshd: Sshd, config: Path, tmp_path: Path, master_host: str = "h1") -> list[str]:
    return ["--config", str(config), "-F", str(sshd.config), "--master-host", master_host, "--python", sys.executable,
            "--remote-dir", str(tmp_path / "remote")]  # fmt: skip


def test_launch_brings_up_master_and_three_walls_reports_a_killed_wall_and_restarts_it(sshd, launches, tmp_path):
    config = three_host_config(tmp_path)
    walls = {w["name"]: w["host"] for w in yaml.safe_load(config.read_text())["walls"]}
    args = common(sshd, config, tmp_path)
    run = tmp_path / "run"
    session = launches("start", *args, "--out", str(run), "--restart",
                       "--master-args=--loop --wait-walls 60 --duration 300", "--wall-args=--renderer null")  # fmt: skip
    pids = {}
    for name, host in {"master": "h1", **walls}.items():
        pids[name] = int(session.expect(rf"{name}: running on {host} as pid (\d+)", 60).split(" pid ")[1].split()[0])
    for name in walls:  # each wall's own log line, and the master's, with their names in front
        session.expect(rf"^{name}\s* \| .*wall {name}: drawing from frame", 60)
        session.expect(rf"^master\s* \| .*wall {name} joined", 60)

    status = cave("launch", "status", *args)
    assert status.returncode == 0, status.stdout + status.stderr
    for name, pid in pids.items():
        assert re.search(rf"^{name}\s+h\d\s+running, pid {pid}$", status.stdout, re.M), status.stdout

    os.kill(pids["left"], signal.SIGKILL)
    died = session.expect(r"left: died on h1 \(status 137 \(SIGKILL\)", 30)
    assert f"pid {pids['left']}" in died and "no error line; last line:" in died
    session.expect(r"left: restarting in 1 s \(restart 1 of 5\)", 10)
    again = int(session.expect(r"left: running on h1 as pid (\d+)", 60, new=True).split(" pid ")[1].split()[0])
    assert again != pids["left"] and alive(again)
    session.expect(r"^master\s* \| .*wall left (is back|joined)", 60, new=True)

    # `cave launch stop NODE` from another terminal: stopped, not restarted
    stop = cave("launch", "stop", "right", *args)
    assert stop.returncode == 0 and re.search(rf"^right\s+h3\s+stopped \(pid {pids['right']}\)$", stop.stdout, re.M), (
        stop.stdout + stop.stderr
    )
    session.expect(r"right: stopped on h3", 30)
    status = cave("launch", "status", *args)
    assert status.returncode == 3 and re.search(r"^right\s+h3\s+not running$", status.stdout, re.M), status.stdout
    assert re.search(rf"^left\s+h1\s+running, pid {again}$", status.stdout, re.M), status.stdout

    session.p.send_signal(signal.SIGINT)  # the operator's Ctrl-C: every node stopped, none left behind
    assert session.wait(scaled(60)) == 0, session.text
    session.expect(r"stop asked: stopping every node", 1)
    assert "right: restarting" not in session.text
    for name, pid in {**pids, "left": again}.items():
        assert not alive(pid), f"{name} (pid {pid}) still runs after the session ended"
    left_log = (run / "wall-left.log").read_text()
    assert len(re.findall(r"^cave-launch: started \d+", left_log, re.M)) == 2, left_log
    assert len(re.findall(r"^== .* on h1: .* wall left --config", left_log, re.M)) == 2, left_log
    assert re.search(r"^cave-launch: exit 137$", left_log, re.M), left_log
    assert "wall front: drawing from frame" in (run / "wall-front.log").read_text()
    assert sorted(p.name for p in run.iterdir()) == ["master.log", "plan.txt", "wall-front.log", "wall-left.log", "wall-right.log"]
    status = cave("launch", "status", *args)
    assert status.returncode == 3 and status.stdout.count("not running") == 4, status.stdout


def test_session_ends_with_the_master_and_stops_the_walls(sshd, launches, tmp_path):
    config = three_host_config(tmp_path)
    args = common(sshd, config, tmp_path)
    session = launches("start", *args, "--out", str(tmp_path / "run"),
                       "--master-args=--frames 30 --wait-walls 60", "--wall-args=--renderer null")  # fmt: skip
    assert session.wait(scaled(120)) == 0, session.text
    session.expect(r"master: ended on h1 \(status 0\)", 1)
    session.expect(r"^master\s* \| .*30 frames", 1)
    for name in ("left", "front", "right"):  # still running when the master ended: stopped by the launcher
        session.expect(rf"{name}: (stopped|ended) on h\d", 1)
    status = cave("launch", "status", *args)
    assert status.returncode == 3 and status.stdout.count("not running") == 4, status.stdout


def test_a_node_that_fails_shows_its_error_line_and_an_unreachable_host_its_ssh_error(sshd, launches, tmp_path):
    config = three_host_config(tmp_path)
    # the master on a dead host: ssh's own error
    session = launches("start", "master", *common(sshd, config, tmp_path, master_host="dead"),
                       "--out", str(tmp_path / "run1"))  # fmt: skip
    assert session.wait(scaled(60)) == 1, session.text
    session.expect(r"master: ssh to dead failed: .*Connection refused", 1)
    session.expect(r"nodes that failed: master", 1)
    # a wall with a bad option: the wall's error line, restarted with --restart, then given up
    session = launches("start", "left", *common(sshd, config, tmp_path), "--out", str(tmp_path / "run2"),
                       "--wall-args=--renderer null --bogus", "--restart", "--max-restarts", "1")  # fmt: skip
    assert session.wait(scaled(60)) == 1, session.text
    line = r"left: died on h1 \(status 2, pid \d+\): cave wall: error: unrecognized arguments: --bogus"
    assert len(re.findall(line, session.text)) == 2, session.text
    session.expect(r"left: restarting in 1 s \(restart 1 of 1\)", 1)
    session.expect(r"left: not restarted again \(1 restarts\)", 1)
    session.expect(r"nodes that failed: left", 1)


def test_a_launcher_that_dies_leaves_no_node_behind(sshd, launches, tmp_path):
    """SIGKILL of ``cave launch``: each ssh session hangs up and the start script stops its node."""
    config = three_host_config(tmp_path)
    args = common(sshd, config, tmp_path)
    session = launches("start", "front", *args, "--out", str(tmp_path / "run"), "--wall-args=--renderer null")
    pid = int(session.expect(r"front: running on h2 as pid (\d+)", 60).split(" pid ")[1].split()[0])
    session.expect(r"^front\s* \| .*waiting for the master", 60)
    fd = os.pidfd_open(pid)  # readable once the process has ended: an event to wait on, no polling
    try:
        session.p.kill()  # the launcher only: its ssh clients run in sessions of their own
        readable, _, _ = select.select([fd], [], [], 30)
        assert readable, f"the wall (pid {pid}) still runs 30 s after its launcher was killed"
    finally:
        os.close(fd)
    status = cave("launch", "status", "front", *args)
    assert status.returncode == 3 and re.search(r"^front\s+h2\s+not running$", status.stdout, re.M), status.stdout
