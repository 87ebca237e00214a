"""Runtime hardening (issue 21, points 6, 7, 10, 12, 16).

6. plaintext beyond loopback is refused unless ``cluster.security.plaintext`` says so;
7. ``cave launch``'s pid files: forged ones are refused, quoting survives a fish login shell,
   a start script that never ran is not "status 0";
10. sample time that jumps back restarts the eye switches' clocks (one warning);
12. a failed application ``update`` publishes nothing new;
16. a wall's own long frame is not the master's silence.
"""

from __future__ import annotations

import json
import logging
import math
import os
import shlex
import shutil
import stat
import subprocess
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import pytest
import yaml

from cave.config import default_config_path, dump_config, load_config
from cave.config.load import ConfigError, parse_config
from cave.geometry.samples import TrackerSample
from tests.timing import scaled

ROOT = Path(__file__).resolve().parents[2]
CONFIG = load_config(default_config_path())


# --- 6. secure by default ---------------------------------------------------------------------


def _cluster(master: str, ready: str = "tcp://127.0.0.1:*", **security):
    return replace(CONFIG.cluster, master=master, ready=ready, security=replace(CONFIG.cluster.security, **security))


@pytest.mark.parametrize(("master", "ready", "exposed"), [("tcp://0.0.0.0:*", "tcp://127.0.0.1:*", "tcp://0.0.0.0:*"),
                                                          ("tcp://127.0.0.1:*", "tcp://*:*", "tcp://*:*")])  # fmt: skip
def test_a_plaintext_master_beyond_loopback_refuses_to_start_naming_cluster_security(master, ready, exposed):
    from cluster.sockets import SecurityError, master_link, new_context

    ctx = new_context()
    try:
        with pytest.raises(SecurityError) as info:
            master_link(ctx, _cluster(master, ready))
    finally:
        ctx.term()  # nothing was left open: the context ends at once
    text = str(info.value)
    assert "\n" not in text and exposed in text and "127.0.0.1" not in text
    assert "cluster.security" in text and "plaintext: true" in text and "curve" in text


def test_plaintext_beyond_loopback_binds_when_the_config_says_so_and_still_warns(caplog):
    from cluster.sockets import master_link, new_context

    ctx = new_context()
    with caplog.at_level(logging.WARNING, logger="cave.cluster"):
        link = master_link(ctx, _cluster("tcp://0.0.0.0:*", plaintext=True))
    try:
        assert link.endpoints[0].startswith("tcp://0.0.0.0:")
    finally:
        link.close()
        ctx.term()
    assert [r.levelno for r in caplog.records if "plaintext" in r.getMessage()] == [logging.WARNING]


def _config_data(**security) -> dict:
    data = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    data["cluster"]["security"] = security
    return data


def test_the_plaintext_key_loads_dumps_and_reads_back():
    config = parse_config(_config_data(plaintext=True), base=ROOT / "config", path="t.yaml")
    assert config.cluster.security.plaintext is True and CONFIG.cluster.security.plaintext is False
    dumped = yaml.safe_load(dump_config(config))  # `cave check --dump` writes it, and it reads back
    assert dumped["cluster"]["security"]["plaintext"] is True
    assert parse_config(dumped, base=ROOT / "config", path="d.yaml").cluster.security == config.cluster.security
    with pytest.raises(ConfigError) as info:
        parse_config(_config_data(plaintext="yes"), base=ROOT / "config", path="t.yaml")
    assert info.value.errors == ["t.yaml: cluster.security.plaintext: expected true or false, got str 'yes'"]


def test_the_tracking_server_refuses_to_publish_beyond_loopback_in_plaintext(tmp_path, capsys):
    from tools import roles

    args = ["--source", "replay", "--speed", "0", "--count", "1", "--publish", "tcp://0.0.0.0:*"]
    assert roles.track(["--config", str(default_config_path()), *args]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("error: cave track") and "tcp://0.0.0.0:*" in line
    assert "cluster.security: {plaintext: true}" in line and "cluster.security.curve" not in line  # it has none
    allowed = tmp_path / "walls.yaml"
    data = _config_data(plaintext=True)
    data["tracking"]["log"] = str(ROOT / "config" / "demo_tracklog.jsonl")
    allowed.write_text(yaml.safe_dump(data))
    assert roles.track(["--config", str(allowed), *args]) == 0
    assert "error" not in capsys.readouterr().err


# --- 7. cave launch: pid files, quoting, a script that never ran -------------------------------

LINUX = pytest.mark.skipif(not os.path.exists("/proc/self/stat"), reason="needs /proc")


def _sh(script: str, shell: tuple[str, ...] = ("sh", "-c")) -> subprocess.CompletedProcess:
    """Run ``script`` with a stdin that stays open until it ends, as ssh's does: the start script's
    watcher stops the node when its stdin ends (a launcher that died), so /dev/null there raced
    the node (exit 143 instead of the node's own, under fish, in a clean-clone run)."""
    keep, hold = os.pipe()
    try:
        return subprocess.run([*shell, script], stdin=keep, capture_output=True, text=True,
                              timeout=scaled(30))  # fmt: skip
    finally:
        os.close(keep)
        os.close(hold)


def _identity(pid: int) -> str:
    start = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[19]
    boot = Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    return f"{pid} {boot} {start}\n"


@LINUX
@pytest.mark.parametrize("forgery", ["folder others can write", "folder its group can write",
                                     "file others can write", "file of another user"])  # fmt: skip
def test_a_forged_pid_file_is_refused_and_nothing_is_signalled(tmp_path, forgery):
    from tools import remote
    from tools.remote import NodePlan

    if forgery == "file of another user" and os.geteuid() != 0:
        pytest.skip("making a file of another user needs root")
    node = NodePlan("front", "wall", "h", ("sleep", "300"))
    folder = tmp_path / "pids"
    folder.mkdir(mode=0o700)
    bystander = subprocess.Popen(["sleep", "300"])  # a process of this user the forged file names exactly
    try:
        pidfile = folder / "wall-front.pid"
        pidfile.write_text(_identity(bystander.pid))
        pidfile.chmod(0o600)
        if forgery == "folder others can write":
            folder.chmod(0o777)
        elif forgery == "folder its group can write":
            folder.chmod(0o770)
        elif forgery == "file others can write":
            pidfile.chmod(0o666)
        else:
            os.chown(pidfile, 65534, 65534)
        for script in (remote.stop_script, remote.status_script, remote.start_script):
            done = _sh(script(node, str(folder)))
            assert done.returncode == remote.UNSAFE_PID_FILE, (script.__name__, done.stdout, done.stderr)
            (line,) = done.stdout.strip().splitlines()
            assert line.startswith("error: ") and str(folder) in line and "refus" in line, line
            assert bystander.poll() is None and pidfile.exists()
        folder.chmod(0o700)
        if forgery != "file of another user":  # made right again, the same line is "the node"
            pidfile.chmod(0o600)
            assert _sh(remote.status_script(node, str(folder))).stdout.strip() == f"cave-launch: running {bystander.pid}"
    finally:
        bystander.kill()
        bystander.wait()


def test_stop_and_status_report_a_refused_pid_file_as_its_error_line_not_as_an_ssh_failure():
    import io

    from tools import remote
    from tools.remote import NodePlan

    line = "error: refusing the pid folder /tmp/x: others can write to it (chmod go-w it)"
    stream = io.StringIO()
    assert remote.report([(NodePlan("front", "wall", "h1", ("cave",)), remote.UNSAFE_PID_FILE, [line])], stream) == (0, 1)
    assert stream.getvalue().split() == ["front", "h1", *line.split()]


@LINUX
def test_the_start_script_writes_a_private_folder_and_pid_file_whatever_the_umask(tmp_path):
    from tools import remote
    from tools.remote import NodePlan

    folder = tmp_path / "new"
    node = NodePlan("front", "wall", "h", ("sleep", "300"))
    start = subprocess.Popen(["sh", "-c", "umask 000; " + remote.start_script(node, str(folder))],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert start.stdout is not None
        line = start.stdout.readline()
        assert line.startswith("cave-launch: started "), line
        for path in (folder, folder / "wall-front.pid"):
            assert stat.S_IMODE(path.stat().st_mode) & 0o022 == 0, oct(path.stat().st_mode)
        stop = _sh(remote.stop_script(node, str(folder), grace_s=5))
        assert stop.stdout.startswith("cave-launch: stopped "), stop.stdout + stop.stderr
        assert start.wait(scaled(10)) == 143
    finally:
        if start.poll() is None:
            start.kill()
            start.wait()


@LINUX
@pytest.mark.parametrize("shell", ["sh", "bash", "dash", "fish", "tcsh", "csh"])
def test_a_path_with_a_backslash_and_a_quote_survives_every_login_shell(tmp_path, shell):
    from tools import remote
    from tools.remote import NodePlan

    if shutil.which(shell) is None:
        pytest.skip(f"{shell} is not installed (.ci/run installs fish)")
    folder = tmp_path / "a\\'b \"c\" $d"
    node = NodePlan("front", "wall", "h", ("sh", "-c", "echo \"$0\"; exit 3", "it's \\' \"q\""))
    login = remote.ssh_argv("h", remote.start_script(node, str(folder)))[-1]  # what ssh hands the login shell
    done = _sh(login, (shell, "-c"))
    assert done.returncode == 3, done.stdout + done.stderr
    lines = done.stdout.splitlines()  # the node's line and the launcher's "started" come in either order
    assert "it's \\' \"q\"" in lines and lines[-1] == "cave-launch: exit 3", done.stdout
    assert folder.is_dir() and not (folder / "wall-front.pid").exists()


@pytest.mark.parametrize("text", ["", "'", "\\", "\\'", "''", "a b", "$HOME `x` \"q\" !1 *", "it's\\\\'\\"])
def test_login_quote_is_one_word_posix_reads_back(text):
    from tools.remote import login_quote

    assert shlex.split(login_quote(text)) == [text]


def test_a_start_whose_script_never_ran_is_a_failure_not_status_0(tmp_path, caplog):
    from tools import remote
    from tools.remote import NodePlan

    fake_ssh = tmp_path / "ssh"  # a login shell that could not parse the script, and exits 0 (fish does)
    fake_ssh.write_text("#!/bin/sh\necho \"fish: Unexpected end of string, quotes are not balanced\"\nexit 0\n")
    fake_ssh.chmod(0o755)
    out = tmp_path / "run"
    out.mkdir()
    session = remote.Session([NodePlan("master", "master", "m", ("cave", "master"))], out, None, "d", False, 0,
                             ssh=str(fake_ssh))  # fmt: skip
    with caplog.at_level(logging.INFO, logger="cave.launch"):
        assert session.run() == 1
    errors = [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR]
    assert errors[0] == ("master: the start script did not run on m (the login shell ended with status 0 "
                         "before it reported): fish: Unexpected end of string, quotes are not balanced")
    assert not any("ended on m (status 0)" in r.getMessage() for r in caplog.records)


# --- 10. sample time that jumps back ----------------------------------------------------------


def _turning(switch, t0: float, n: int, rate: float, dt: float = 0.01) -> None:
    """``n`` samples from ``t0``: the line of sight turns at ``rate`` rad/s about +y."""
    for k in range(n):
        a = rate * k * dt
        switch.update(t0 + k * dt, (0.0, 0.0, 0.0), (math.sin(a), 0.0, -math.cos(a)), (0.0, 0.0, -1.0))


def test_a_switch_whose_clock_jumps_back_restarts_with_one_warning(caplog):
    from cave.model.switching import NO_EYE, EyeSwitch

    switch = EyeSwitch()
    _turning(switch, 1000.0, 50, rate=10.0)  # fast: switching, one eye without its highlight
    assert switch.state.switching and switch.state.suppressed != NO_EYE
    with caplog.at_level(logging.WARNING, logger="cave.switching"):
        _turning(switch, 0.0, 360, rate=0.0)  # the log starts again at 0 s, the head still
    assert switch.rejected == 0 and switch.restarts == 1
    assert switch.state.t == pytest.approx(3.59) and not switch.state.switching
    assert switch.state.suppressed == NO_EYE
    (line,) = [r.getMessage() for r in caplog.records]
    assert "1000.49 s" in line and "0 s" in line and "restart" in line
    switch.update(3.585, (0.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 0.0, -1.0))  # 5 ms out of order: not a jump
    assert switch.rejected == 1 and switch.restarts == 1


def _head(t: float, yaw: float) -> TrackerSample:
    return TrackerSample(t, "head", (0.0, 1.6, 0.0), (0.0, math.sin(yaw / 2), 0.0, math.cos(yaw / 2)))


def test_the_composer_restarts_every_switch_on_a_head_clock_that_jumps_back(caplog):
    from cave.frame.compose import FrameComposer
    from cave.model.switching import NO_EYE

    composer = FrameComposer(CONFIG)
    for k in range(50):
        composer.update(_head(1000.0 + k * 0.01, 10.0 * k * 0.01))
    assert any(s.state.switching for s in composer.switches)
    with caplog.at_level(logging.WARNING):
        for k in range(360):
            composer.update(_head(k * 0.01, 0.5))
    assert composer.clock_restarts == 1
    assert all(s.state.t == pytest.approx(3.59) and s.state.suppressed == NO_EYE for s in composer.switches)
    assert [o.suppressed for o in composer.compose(1).objects] == [NO_EYE] * len(composer.switches)
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 1 and "head sample time jumped back" in lines[0], lines


def test_navigation_steps_go_on_after_the_clock_jumps_back():
    from cave.frame.navigation import Navigator

    nav = Navigator(CONFIG.navigation, CONFIG.tracking.wand_to_tip)
    steps = [nav._advance(t) for t in (1000.0, 1000.05, 1000.04, 0.0, 0.05, 0.1)]
    assert steps == pytest.approx([0.0, 0.05, 0.0, 0.0, 0.05, 0.05])  # 10 ms back: out of order; 1000 s: a restart



def test_a_replayed_log_whose_clock_jumps_back_goes_on_at_its_pace(tmp_path, caplog):
    """1000 s -> 0 s in the log: the samples after the jump keep their 60 Hz pace, not all at once."""
    from cave.wire.tracklog import TrackLogWriter
    from tracking.sources import ReplaySource

    path = tmp_path / "joined.jsonl"
    with TrackLogWriter(path) as w:
        for start in (1000.0, 0.0):
            for k in range(60):
                w.write(_head(start + k / 60.0, 0.0))
    now = [50.0]

    def sleep(dt):
        now[0] += dt

    replay = ReplaySource(str(path), speed=1.0, clock=lambda: now[0], sleep=sleep)
    got = []
    with caplog.at_level(logging.WARNING, logger="cave.tracking"):
        while not replay.finished:
            got += [(now[0], s.t) for s in replay.read(0.005)]
    assert len(got) == 120 and replay.clock_jumps == 1
    times = [t for _, t in got]
    assert all(b > a for a, b in zip(times, times[1:]))  # stamped on one increasing time line
    steps = [b - a for a, b in zip(times, times[1:])]
    assert max(steps) < 1 / 60.0 + 0.01 and min(steps) > 1 / 120.0 - 1e-9  # no burst, no gap at the jump
    assert all(abs(host - t) <= 0.006 for host, t in got)  # each released at its time, none overdue
    (line,) = [r.getMessage() for r in caplog.records]
    assert "1000.983 s to 0.000 s" in line, line

# --- 12. a failed update publishes nothing new ------------------------------------------------


def test_a_failed_update_publishes_nothing_new_and_its_line_names_the_exception_type(caplog):
    from cave.app import Application, decode_payload
    from cave.frame.compose import FrameComposer
    from master.app_host import MasterAppHost

    class Flaky(Application):
        name = "flaky"

        def update(self, master, u):
            master.state["frame"] = -999  # half-way through ...
            master.send({"from": u.frame})
            if u.frame % 2:
                raise KeyError("missing")  # ... it fails
            master.state["frame"] = u.frame

    host = MasterAppHost(CONFIG, Flaky(), FrameComposer(CONFIG))
    published = []
    with caplog.at_level(logging.ERROR, logger="cave.master.app"):
        for n in range(6):
            host.update(n, {})
            state, events = decode_payload(json.loads(host.payload(n, 0.0)), "flaky", Flaky.payload_version, n)
            published.append((state.get("frame"), [e.data for e in events if e.kind == "message"]))
    assert published == [(0, [{"from": 0}]), (0, []), (2, [{"from": 2}]), (2, []), (4, [{"from": 4}]), (4, [])]
    assert host.errors == 3 and host.failed_updates == 3
    (line,) = [r.getMessage() for r in caplog.records]
    assert "flaky.update failed" in line and "KeyError" in line and "\n" not in line


def test_a_failed_update_puts_the_navigation_and_the_objects_it_moved_back():
    import numpy as np

    from cave.app import Application
    from cave.frame.compose import FrameComposer
    from master.app_host import MasterAppHost

    class Mover(Application):
        name = "mover"

        def update(self, master, u):
            master.navigate(np.diag([2.0, 2.0, 2.0, 1.0]))
            master.move_object(master.object_names[0], position=(0.0, 9.0, 0.0), scale=3.0)
            if u.frame == 1:
                raise RuntimeError("after moving")

    composer = FrameComposer(CONFIG)
    host = MasterAppHost(CONFIG, Mover(), composer)
    first = composer.compose(0)
    host.update(1, {})  # fails: nothing it moved reaches the FRAME
    failed = composer.compose(1)
    assert (failed.navigation, failed.objects) == (first.navigation, first.objects)
    host.update(2, {})  # succeeds: it all does
    moved = composer.compose(2)
    assert moved.navigation[0] == pytest.approx(2.0) and moved.objects[0] != first.objects[0]


# --- 16. a wall's own long frame is not the master's silence ------------------------------------


class _Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class _Inbox:
    def __init__(self, clock: _Clock) -> None:
        self.clock, self.waiting, self.bad = clock, [], 0

    def drain(self, timeout: float = 0.0) -> list:
        from cluster.inbox import Received

        out, self.waiting = [Received(m) for m in self.waiting], []
        if not out:
            self.clock.t += timeout  # listening: the master's silence
        return out

    def close(self) -> None:
        pass


class _SlowRenderer:
    """A renderer whose every frame takes ``seconds`` of the fake clock."""

    def __init__(self, clock: _Clock, seconds: float) -> None:
        from wall_node.renderer import NullRenderer

        self.inner, self.clock, self.seconds = NullRenderer(), clock, seconds

    def render(self, wf) -> None:
        self.inner.render(wf)
        self.clock.t += self.seconds

    def __getattr__(self, name):
        return getattr(self.inner, name)


def test_a_wall_whose_own_frame_took_long_is_not_waiting_for_the_master(caplog):
    from cave.wire.protocol import Frame, Message, Swap
    from wall_node.node import WallNode

    clock = _Clock()
    inbox = _Inbox(clock)
    link = SimpleNamespace(inbox=inbox, out=SimpleNamespace(send=lambda m: True, close=lambda: None),
                           close=lambda: None)  # fmt: skip
    node = WallNode(CONFIG, "front", lambda: link, _SlowRenderer(clock, 2.5), clock=clock, scene=[])
    frame = Frame(0.0, (0.0, 1.6, 0.0), (0.0, 0.0, 0.0, 1.0), (-0.03, 1.6, 0.0), (0.03, 1.6, 0.0))
    with caplog.at_level(logging.INFO, logger="cave.wall"):
        for n in range(1, 4):  # each frame takes 2.5 s here; the master answers at once every time
            inbox.waiting.append(Message(frame, frame=n))
            node.poll(0.0)
            inbox.waiting.append(Message(Swap(), frame=n))
            node.poll(0.0)
        assert node.presented == 3 and node.state == "running"
        assert not [r for r in caplog.records if "waiting for the master" in r.getMessage()]
        for _ in range(12):  # then the master is silent while the wall listens: that is waiting
            node.poll(0.1)
    assert node.state == "waiting"
    assert [r.levelno for r in caplog.records if "waiting for the master" in r.getMessage()] == [logging.WARNING]
