"""``cave launch``'s pure parts: the plan (host, node, argv), the remote scripts, the ssh command."""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import pytest

from cave.config import default_config_path, load_config
from cave.errors import CaveError
from tests.integration.helpers import alive
from tests.timing import scaled
from tools import remote
from tools.remote import LaunchError, LaunchOptions, NodePlan

OPTS = LaunchOptions(remote_config="/etc/cave/walls.yaml")


@pytest.fixture(scope="module")
def config():
    base = load_config(default_config_path())
    walls = tuple(replace(w, host=f"render{k + 1}") for k, w in enumerate(base.walls))
    cluster = replace(base.cluster, master="tcp://cave-master:5550", ready="tcp://cave-master:5551")
    return replace(base, walls=walls, cluster=cluster)


def test_plan_puts_the_master_on_the_host_of_cluster_master_and_each_wall_on_its_host(config):
    nodes = remote.plan(config, OPTS)
    assert [(n.name, n.kind, n.host) for n in nodes] == [("master", "master", "cave-master")] + [
        (w.name, "wall", f"render{k + 1}") for k, w in enumerate(config.walls)
    ]
    assert nodes[0].argv == ("cave", "master", "--config", "/etc/cave/walls.yaml")
    front = next(n for n in nodes if n.name == "front")
    assert front.argv == ("cave", "wall", "front", "--config", "/etc/cave/walls.yaml")


def test_options_name_the_remote_command_hosts_and_extra_arguments(config):
    o = replace(OPTS, remote_cave=("/opt/py/bin/python", "-m", "tools.cli"), master_host="admin@m1",
                master_args=("--frames", "30"), wall_args=("--renderer", "null"))  # fmt: skip
    nodes = remote.plan(config, o, only=("master", "left"))
    assert [(n.name, n.host) for n in nodes] == [("master", "admin@m1"), ("left", "render1")]
    assert nodes[0].argv == ("/opt/py/bin/python", "-m", "tools.cli", "master", "--config", "/etc/cave/walls.yaml",
                             "--frames", "30")  # fmt: skip
    assert nodes[1].argv[-2:] == ("--renderer", "null")


def test_a_master_address_without_a_host_needs_master_host(config):
    wild = replace(config, cluster=replace(config.cluster, master="tcp://*:5550"))
    with pytest.raises(LaunchError, match=r"cluster.master \(--master-host\) 'tcp://\*:5550' names no host"):
        remote.plan(wild, OPTS)
    assert remote.plan(wild, replace(OPTS, master_host="m1"))[0].host == "m1"
    assert remote.host_of("tcp://[fe80::1]:5550", "x") == "fe80::1"
    assert remote.host_of("tcp://localhost:*", "x") == "localhost"
    with pytest.raises(LaunchError, match="is not tcp://HOST:PORT"):
        remote.host_of("ipc:///tmp/cave", "cluster.master")


def test_a_tracking_server_runs_first_on_the_host_of_tracking_server(config):
    served = replace(config, tracking=replace(config.tracking, source="server", server="tcp://tracker:5560"))
    with pytest.raises(LaunchError, match="tracking.source is server: name the tracker"):
        remote.plan(served, OPTS)
    o = replace(OPTS, track_args=("--source", "fastrak", "--port", "/dev/ttyUSB0"))
    track = remote.plan(served, o)[0]
    assert (track.name, track.host) == ("track", "tracker")
    assert track.argv == ("cave", "track", "--config", "/etc/cave/walls.yaml", "--publish", "tcp://tracker:5560",
                          "--source", "fastrak", "--port", "/dev/ttyUSB0")  # fmt: skip
    assert remote.plan(served, replace(o, tracker_host="t2"))[0].host == "t2"
    assert [n.name for n in remote.plan(config, OPTS)][0] == "master"  # no server: no track node


@pytest.mark.parametrize(
    "change, message",
    [
        ({"host": "-oProxyCommand=touch /tmp/x"}, r"walls\[0\].host: '-oProxyCommand=touch /tmp/x' is not a host"),
        ({"host": ""}, r"walls\[0\].host: '' is not a host"),
        ({"host": "a;touch x"}, r"walls\[0\].host: 'a;touch x' is not a host name .*letters, digits"),
        ({"host": "h$(id)"}, r"walls\[0\].host: 'h\$\(id\)' is not a host"),
        ({"name": "master"}, r"walls\[0\].name 'master': cave launch names its master"),
    ],
)
def test_bad_walls_are_refused_naming_the_key(config, change, message):
    bad = replace(config, walls=(replace(config.walls[0], **change), *config.walls[1:]))
    with pytest.raises(LaunchError, match=message) as err:
        remote.plan(bad, OPTS)
    assert isinstance(err.value, CaveError) and isinstance(err.value, ValueError)


def test_unknown_nodes_and_clashing_file_names_are_refused(config):
    with pytest.raises(LaunchError, match=r"no node named 'ceiling' \(nodes: master, left, front, right\)"):
        remote.plan(config, OPTS, only=("ceiling",))
    clash = replace(config, walls=(replace(config.walls[0], name="a b"), replace(config.walls[1], name="a_b"),
                                   *config.walls[2:]))  # fmt: skip
    with pytest.raises(LaunchError, match="same file name 'wall-a_b'"):
        remote.plan(clash, OPTS)


def test_ssh_argv_is_batch_mode_with_the_config_file_and_the_script_quoted_whole():
    script = remote.start_script(NodePlan("it's", "wall", "h1", ("cave", "wall", "it's", "--config", "/a b/w.yaml")),
                                 "run dir")  # fmt: skip
    argv = remote.ssh_argv("h1", script, "/tmp/ssh config", tty=True, options=["ConnectTimeout=3"])
    assert argv[:3] == ["ssh", "-F", "/tmp/ssh config"]
    opts = [argv[k + 1] for k, a in enumerate(argv) if a == "-o"]
    assert opts[0] == "ConnectTimeout=3" and "BatchMode=yes" in opts and "LogLevel=ERROR" in opts  # first wins
    assert argv[-3:-1] == ["-tt", "h1"]
    words = shlex.split(argv[-1])  # what the remote login shell sees
    assert words[:3] == ["exec", "/bin/sh", "-c"] and words[3] == script and len(words) == 4
    assert "cave wall 'it'\"'\"'s' --config '/a b/w.yaml'" in script  # the node's argv quoted for sh
    assert "'run dir'/wall-it_s.pid" in script
    assert remote.ssh_argv("h1", "true")[-3] == "-T"
    with pytest.raises(LaunchError, match="not a host name"):
        remote.ssh_argv("-oProxyCommand=x", "true")


def test_scripts_share_the_pid_file_and_stop_escalates_after_the_grace():
    node = NodePlan("master", "master", "m", ("cave", "master"))
    pid = ".cave-launch/master.pid"
    assert pid in remote.start_script(node, ".cave-launch") and pid in remote.status_script(node, ".cave-launch")
    stop = remote.stop_script(node, ".cave-launch", grace_s=2.5)
    assert pid in stop and "[ $n -lt 25 ]" in stop and "sig TERM $p" in stop and "sig KILL $p" in stop
    assert f"exit {remote.ALREADY_RUNNING}" in remote.start_script(node, ".cave-launch")


def test_markers_error_lines_and_exit_texts():
    assert remote.parse_marker("cave-launch: started 123 render1") == ("started", "123 render1")
    assert remote.parse_marker("cave-launch: not-running") == ("not-running", "")
    assert remote.parse_marker("wall front: cave-launch: started") is None
    lines = ["cave.wall INFO: wall front: waiting", "error: walls.yaml: walls[0].resolution: must be positive",
             "cave.wall INFO: bye", "cave-launch: exit 2"]  # fmt: skip
    assert remote.error_line(lines) == "error: walls.yaml: walls[0].resolution: must be positive"
    assert remote.error_line(["Traceback (most recent call last):", '  File "x"', "OSError: [Errno 98] in use"]) == (
        "OSError: [Errno 98] in use"
    )
    assert remote.error_line(["cave.wall INFO: presented 60 frames", "cave-launch: exit 137"]) == (
        "no error line; last line: cave.wall INFO: presented 60 frames"
    )
    assert remote.error_line(["cave-launch: exit 1"]) == "(no output)"
    assert remote.exit_text(137) == "status 137 (SIGKILL)" and remote.exit_text(2) == "status 2"


@pytest.mark.parametrize(
    "args, message",
    [
        (["status", "ceiling"], "no node named 'ceiling' (nodes: master, left, front, right)"),
        (["status", "--master-host=-oProxyCommand=x"], "--master-host: '-oProxyCommand=x' is not a host name an ssh "
                                                       "destination can be (letters, digits and _ . @ : % [ ] - only)"),  # fmt: skip
        (["status", "-F", "/nonexistent/ssh_config"], "-F /nonexistent/ssh_config: no such file"),
        (["start", "--max-restarts", "-1"], "--max-restarts must be 0 or more, got -1"),
        (["start", "--wall-args=--out 'x"], "--wall-args \"--out 'x\": No closing quotation"),
    ],
)
def test_bad_requests_are_one_line_errors_before_any_ssh(args, message, capsys):
    assert remote.main(args) == 2
    assert capsys.readouterr().err.strip().splitlines() == [f"error: {message}"]


def test_out_must_be_a_new_or_empty_folder(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    assert remote.main(["start", "--master-host", "m", "--out", str(tmp_path / "file")]) == 2
    assert capsys.readouterr().err.strip() == f"error: --out {tmp_path / 'file'} is a file, not a folder"
    assert remote.main(["start", "--master-host", "m", "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err.strip() == f"error: --out {tmp_path} is not empty; choose another folder for " \
                                              "this session's logs"  # fmt: skip


# --- the scripts, run by the local sh: identity-checked pid files, process groups, one line ---------------------

LINUX = pytest.mark.skipif(not os.path.exists("/proc/self/stat") or shutil.which("sh") is None, reason="needs /proc")
NODE = NodePlan("a/b", "wall", "h", ("sleep", "300"))


def sh(script: str, timeout: float = 30) -> subprocess.CompletedProcess:
    return subprocess.run(["sh", "-c", script], stdin=subprocess.DEVNULL, capture_output=True, text=True,
                          timeout=timeout)  # fmt: skip


def test_scripts_are_one_line_sh_run_explicitly_by_sh():
    for script in (remote.start_script(NODE, "d"), remote.stop_script(NODE, "d"), remote.status_script(NODE, "d")):
        assert "\n" not in script  # a csh/tcsh login refuses a newline inside quotes
        assert subprocess.run(["sh", "-n", "-c", script], timeout=scaled(10)).returncode == 0
        words = shlex.split(remote.ssh_argv("h", script)[-1])
        assert words[:3] == ["exec", "/bin/sh", "-c"] and words[3] == script


def test_log_files_are_named_by_file_stem_inside_the_run_folder(tmp_path):
    session = remote.Session([NODE, NodePlan("master", "master", "m", ("cave",))], tmp_path, None, "d", False, 0)
    for node in session.nodes.values():
        node.log.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["master.log", "wall-a_b.log"]


@LINUX
@pytest.mark.parametrize("content", ["-1", "1", "0", "abc", "", "{pid}", "{pid} {boot} 1", "{pid} other-boot {start}"])
def test_a_pid_file_that_names_no_live_node_is_stale_and_nothing_is_signalled(tmp_path, content):
    bystander = subprocess.Popen(["sleep", "300"])  # an unrelated process a stale pid file names
    try:
        start = Path(f"/proc/{bystander.pid}/stat").read_text().rpartition(")")[2].split()[19]
        boot = Path("/proc/sys/kernel/random/boot_id").read_text().strip()
        pidfile = tmp_path / "wall-a_b.pid"
        for script, expect in ((remote.status_script, "cave-launch: not-running"),
                               (remote.stop_script, "cave-launch: not-running")):  # fmt: skip
            pidfile.write_text(content.format(pid=bystander.pid, boot=boot, start=start) + "\n")
            done = sh(script(NODE, str(tmp_path)))
            assert (done.returncode, done.stdout.strip()) == (0, expect), done.stderr
            assert not pidfile.exists() and bystander.poll() is None
        pidfile.write_text(f"{bystander.pid} {boot} {start}\n")  # the same line naming it right: it is "the node"
        assert sh(remote.status_script(NODE, str(tmp_path))).stdout.strip() == f"cave-launch: running {bystander.pid}"
    finally:
        bystander.kill()
        bystander.wait()


@LINUX
@pytest.mark.skipif(shutil.which("setsid") is None, reason="needs setsid")
def test_stop_ends_the_nodes_process_group_so_a_wrapper_does_not_leave_the_node_behind(tmp_path):
    inner = tmp_path / "inner.pid"
    wrapper = NodePlan("a/b", "wall", "h", ("sh", "-c", f"sleep 300 & echo $! > {inner}; wait"))  # no exec
    start = subprocess.Popen(["sh", "-c", remote.start_script(wrapper, str(tmp_path))], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert start.stdout is not None
        line = start.stdout.readline()
        assert line.startswith("cave-launch: started "), line
        pid = int(line.split()[2])
        again = sh(remote.start_script(wrapper, str(tmp_path)))
        assert again.returncode == remote.ALREADY_RUNNING and f"already-running {pid}" in again.stdout
        assert os.getpgid(pid) == pid  # a group of its own
        sleeper = int(inner.read_text())  # written before the wrapper waits; the start line came after setsid
        stop = sh(remote.stop_script(wrapper, str(tmp_path), grace_s=5))
        assert stop.stdout.strip() == f"cave-launch: stopped {pid}", stop.stdout + stop.stderr
        assert start.wait(scaled(10)) == 143 and "stopped-on-request" in start.stdout.read()
        assert not alive(sleeper), "the wrapper's child survived the stop"
        assert not (tmp_path / "wall-a_b.pid").exists()
    finally:
        if start.poll() is None:
            start.kill()
