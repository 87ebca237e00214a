"""``cave launch``: start, stop, restart and watch every node of a CAVE over SSH.

The nodes are the master, the tracking server (only when ``tracking.source`` is ``server``) and
one wall node per ``walls[]`` entry, each on its host: ``walls[].host`` for a wall; for the
master the host of ``cluster.master`` and for the tracking server the host of
``tracking.server`` (the addresses the other nodes connect to), or ``--master-host`` /
``--tracker-host`` where those addresses name no host (``tcp://*:5550``).

SSH is the system's OpenSSH client (``ssh`` as a subprocess) with ``BatchMode=yes``: the
operator's keys, agent and ``~/.ssh/config`` (or ``-F FILE``) are used as they are and no
password is ever asked for. Every node runs ``CAVE master|wall NAME|track --config PATH`` where
``CAVE`` is ``--remote-cave`` (default ``cave``) or ``--python PY`` (``PY -m tools.cli``) and
``PATH`` is ``--remote-config``: the same walls.yaml path on every host.

Parts, so that the plan can be tested without SSH:

* :func:`plan` (pure): config + options -> one :class:`NodePlan` (name, host, remote argv) per node;
* :func:`start_script` / :func:`stop_script` / :func:`status_script` (pure): the POSIX ``sh``
  text run on the node's host. The start script runs the node in the background, writes its pid
  to ``<remote-dir>/<node>.pid``, stops the node (SIGTERM) when the session's stdin ends (the
  launcher or its connection is gone: nothing is left behind) and reports with
  ``cave-launch: EVENT VALUE`` lines (:func:`parse_marker`). The pid folder and files are the
  login's own: made with ``umask 077``, and a pid file that is not a plain file of this user, or
  that lies in a folder another user (or the group) can write, is refused (exit
  :data:`UNSAFE_PID_FILE`, one ``error:`` line) rather than trusted, so a forged pid file cannot
  make ``stop`` signal a process;
* :func:`ssh_argv` (pure): the ``ssh`` command line, the script quoted by :func:`login_quote`
  so that every login shell (sh, bash, csh, tcsh, fish) hands ``/bin/sh`` the same text;
* :class:`Session`: the runner. One ``ssh`` per node, its stdin a pipe never written to; each line it prints goes to the
  console as ``NAME | line`` and to ``<out>/NAME.log``; a node that ends is reported with its
  exit status and its last error line (:func:`error_line`) and, with ``--restart``, started
  again (back-off 1 s doubling to 30 s, at most ``--max-restarts`` times). The session ends when
  the master ends (the other nodes are then stopped) or on Ctrl-C / SIGTERM (every node stopped).

Times are seconds (``time.monotonic()``).
"""

from __future__ import annotations

import argparse
import logging
import queue
import re
import shlex
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import IO

from cave.config import Config, default_config_path, load_config_or_report
from cave.errors import CaveError

log = logging.getLogger("cave.launch")

MARK = "cave-launch:"
#: exit status of a start script that found its node already running
ALREADY_RUNNING = 75
#: exit status of a script that refused the pid folder or file (not the user's own, or writable by others)
UNSAFE_PID_FILE = 77
#: the ssh client's own failure status (connection, authentication, host key)
SSH_FAILED = 255
STOP_GRACE_S = 10.0
#: how a node that was asked to stop may end: itself (0), SIGTERM, SIGINT, SIGHUP (128 + signal)
STOPPED_STATUSES = (0, 128 + signal.SIGTERM, 128 + signal.SIGINT, 128 + signal.SIGHUP)
RESTART_BACKOFF_S = (1.0, 30.0)  # first wait, longest wait
WILDCARD_HOSTS = ("*", "0.0.0.0", "::", "[::]", "")
SSH_OPTIONS = ("BatchMode=yes", "LogLevel=ERROR", "ConnectTimeout=10", "ServerAliveInterval=5",
               "ServerAliveCountMax=3")  # fmt: skip
_ERROR_RX = re.compile(r"\b(error|ERROR|CRITICAL|FATAL|Traceback)\b|^\w*(Error|Exception)\b|denied|refused|not found")


class LaunchError(CaveError, ValueError):
    """A ``cave launch`` request that cannot be planned (bad host, option or node name)."""


@dataclass(frozen=True)
class LaunchOptions:
    """What the command line says about the nodes (see :func:`parse_args`)."""

    remote_config: str  # the walls.yaml path on every host
    remote_cave: tuple[str, ...] = ("cave",)  # the command that runs ``cave`` on the hosts
    master_host: str | None = None
    tracker_host: str | None = None
    master_args: tuple[str, ...] = ()
    wall_args: tuple[str, ...] = ()
    track_args: tuple[str, ...] = ()
    remote_dir: str = ".cave-launch"  # pid files on each host; relative = in the login's home


@dataclass(frozen=True)
class NodePlan:
    name: str  # "master", "track" or the wall's name: the console prefix and the log's name
    kind: str  # "master" | "track" | "wall"
    host: str  # an ssh destination (alias, host name, user@host)
    argv: tuple[str, ...]  # the remote command line, the ``cave`` command included


def host_of(address: str, what: str) -> str:
    """The host of a ZeroMQ ``tcp://HOST:PORT`` address; ``what`` names the key in errors."""
    m = re.fullmatch(r"tcp://(\[[^\]]*\]|[^:/]*):(\d+|\*)", address.strip())
    if m is None:
        raise LaunchError(f"{what} {address!r} is not tcp://HOST:PORT; name the host with the option")
    host = m.group(1)
    if host in WILDCARD_HOSTS:
        raise LaunchError(f"{what} {address!r} names no host (it binds every interface); name the host with the option")
    return host.strip("[]")


_HOST_RX = re.compile(r"[A-Za-z0-9_.@:%\[\]-]+")


def check_host(host: str, what: str) -> str:
    """A usable ssh destination: only ``A-Z a-z 0-9 _ . @ : % [ ] -``, not an option (``-oX=...``)."""
    if not _HOST_RX.fullmatch(host) or host.startswith("-"):
        raise LaunchError(f"{what}: {host!r} is not a host name an ssh destination can be "
                          "(letters, digits and _ . @ : % [ ] - only)")  # fmt: skip
    return host


def plan(config: Config, o: LaunchOptions, only: Sequence[str] = ()) -> tuple[NodePlan, ...]:
    """Every node of ``config`` (or the ``only`` ones), in start order: tracking, master, walls."""
    rc = ("--config", o.remote_config)
    nodes: list[NodePlan] = []
    if config.tracking.source == "server":
        if not any(a == "--source" or a.startswith("--source=") for a in o.track_args):
            raise LaunchError("tracking.source is server: name the tracker for cave track with --track-args, "
                              "e.g. --track-args='--source fastrak --port /dev/ttyUSB0'")  # fmt: skip
        host = o.tracker_host or host_of(config.tracking.server, "tracking.server (--tracker-host)")
        argv = (*o.remote_cave, "track", *rc, "--publish", config.tracking.server, *o.track_args)
        nodes.append(NodePlan("track", "track", check_host(host, "--tracker-host"), argv))
    host = o.master_host or host_of(config.cluster.master, "cluster.master (--master-host)")
    nodes.append(NodePlan("master", "master", check_host(host, "--master-host"),
                          (*o.remote_cave, "master", *rc, *o.master_args)))  # fmt: skip
    for k, wall in enumerate(config.walls):
        if wall.name in ("master", "track"):
            raise LaunchError(f"walls[{k}].name {wall.name!r}: cave launch names its master and tracking "
                              "server so; rename the wall")  # fmt: skip
        nodes.append(NodePlan(wall.name, "wall", check_host(wall.host, f"walls[{k}].host"),
                              (*o.remote_cave, "wall", wall.name, *rc, *o.wall_args)))  # fmt: skip
    stems = [file_stem(n) for n in nodes]
    for stem in stems:
        if stems.count(stem) > 1:
            raise LaunchError(f"walls: two wall names give the same file name {stem!r}; rename one")
    if only:
        names = [n.name for n in nodes]
        unknown = [x for x in only if x not in names]
        if unknown:
            raise LaunchError(f"no node named {', '.join(map(repr, unknown))} (nodes: {', '.join(names)})")
        nodes = [n for n in nodes if n.name in only]
    return tuple(nodes)


def file_stem(node: NodePlan) -> str:
    """The node's file name stem: ``master``, ``track``, ``wall-NAME`` (unsafe characters as ``_``)."""
    return node.kind if node.kind != "wall" else "wall-" + re.sub(r"[^A-Za-z0-9_.-]", "_", node.name)


def _files(node: NodePlan, remote_dir: str) -> tuple[str, str]:
    base = f"{shlex.quote(remote_dir)}/{file_stem(node)}"
    return f"{base}.pid", f"{base}.stop"


def _one_line(lines: Sequence[str]) -> str:
    """``lines`` of ``sh`` as one line (``;`` between commands, none after ``then``, ``do``, ``&``...):
    the ssh login shell gets one line with no newline in its quotes (csh, tcsh and fish logins too)."""
    out = ""
    for line in (x.strip() for x in lines):
        if out:
            out += " " if out.endswith(("&", "|", "{")) or out.split()[-1] in ("then", "do", "else") else "; "
        out += line
    return out


def _helpers(pid: str, folder: str) -> list[str]:
    """Shell functions shared by the scripts; the pid file holds ``PID BOOT START``.

    ``safe``: the pid folder (when it exists) is owned by this user and neither its group nor
    others can write to it, and the pid file (when there is one) is a plain file of this user
    that nobody else can write; else one ``error:`` line and status 1 (the scripts then exit
    :data:`UNSAFE_PID_FILE` and touch nothing);

    ``boot``: this boot's id (``/proc/sys/kernel/random/boot_id``; BSD/macOS: ``kern.boottime``);
    ``since P``: process P's start time (field 22 of ``/proc/P/stat``, counted after the ``comm``
    field's closing parenthesis; elsewhere ``ps -o lstart=``), empty when P does not run;
    ``live``: the pid file names a process of this boot with that start time and a pid > 1 (sets
    ``p``), else the file is removed as stale; ``sig SIG P``: SIG to P's process group when P leads
    one (setsid), else to P alone."""
    d = shlex.quote(folder)
    return [
        f"safe() {{ d={d}; f={pid}; u=$(id -un 2>/dev/null || id -u); [ -d \"$d\" ] || return 0; "
        "if [ ! -O \"$d\" ]; then printf '%s\\n' \"error: refusing the pid folder $d: it is not owned by $u\"; "
        "return 1; fi; case \"$(ls -ldL \"$d\")\" in ?????w*|????????w*) printf '%s\\n' \"error: refusing the "
        "pid folder $d: others can write to it (chmod go-w it)\"; return 1;; esac; "
        "if [ -h \"$f\" ] || { [ -e \"$f\" ] && { [ ! -f \"$f\" ] || [ ! -O \"$f\" ]; }; }; then printf '%s\\n' "
        "\"error: refusing the pid file $f: not a plain file owned by $u\"; return 1; fi; "
        "case \"$(ls -l \"$f\" 2>/dev/null)\" in ?????w*|????????w*) printf '%s\\n' \"error: refusing the pid file "
        "$f: others can write to it\"; return 1;; esac; return 0; }",
        "boot() { cat /proc/sys/kernel/random/boot_id 2>/dev/null || sysctl -n kern.boottime 2>/dev/null | "
        "tr -d '[:space:]'; }",
        'since() { s=$(cat /proc/$1/stat 2>/dev/null) || s=; if [ -n "$s" ]; then s=${s##*)}; set -- $s; '
        '[ $# -ge 20 ] || return 1; shift 19; echo "$1"; else ps -o lstart= -p $1 2>/dev/null | '
        "tr -d '[:space:]'; fi; }",
        f"live() {{ p=; b=; s=; [ -f {pid} ] && read -r p b s < {pid}; "
        f"if expr \"x$p\" : 'x[1-9][0-9]*$' >/dev/null && [ \"$p\" -gt 1 ] 2>/dev/null && [ -n \"$s\" ] && "
        f'[ "$b" = "$(boot)" ] && [ "$s" = "$(since $p)" ]; then return 0; fi; rm -f {pid}; return 1; }}',
        "sig() { if kill -0 -$2 2>/dev/null; then kill -$1 -$2; else kill -$1 $2; fi; }",
    ]  # fmt: skip


def start_script(node: NodePlan, remote_dir: str) -> str:
    """The ``sh`` text (one line) that runs ``node`` on its host until it ends; exits with its status.

    The node runs in a session and process group of its own (``setsid``, where the host has it)
    so that stopping it also stops what a wrapper ``--remote-cave`` started."""
    pid, stop = _files(node, remote_dir)
    cmd = " ".join(shlex.quote(a) for a in node.argv)
    return _one_line([
        f"(umask 077; mkdir -p {shlex.quote(remote_dir)}) || exit 70",
        *_helpers(pid, remote_dir),
        f"safe || exit {UNSAFE_PID_FILE}",
        f'if live; then echo "{MARK} already-running $p"; exit {ALREADY_RUNNING}; fi',
        f"rm -f {stop}",
        "exec 3<&0",
        "S=; command -v setsid >/dev/null 2>&1 && S=setsid",
        f"$S env PYTHONUNBUFFERED=1 {cmd} </dev/null 2>&1 3<&- &",
        "pid=$!",
        # $! is the node itself: setsid forks only when it leads a process group, which a background
        # child of a non-interactive sh never does; wait (5 s at most) for it to lead its own group
        "n=0",
        "until [ -z \"$S\" ] || kill -0 -$pid 2>/dev/null || [ $n -ge 50 ]; do sleep 0.1 2>/dev/null || sleep 1; "
        "n=$((n+1)); done",
        f'if [ -n "$S" ] && kill -0 $pid 2>/dev/null; then kill -0 -$pid 2>/dev/null || echo "{MARK} no-group $pid"; fi',
        # the session's stdin ends when the launcher (or its connection) is gone: stop the node
        "{ while read -r _ <&3; do :; done; sig TERM $pid; } >/dev/null 2>&1 &",
        "watch=$!",
        "exec 3<&-",
        "trap 'sig TERM $pid 2>/dev/null' HUP TERM INT",
        f'(umask 077; echo "$pid $(boot) $(since $pid)" > {pid})',
        f'echo "{MARK} started $pid $(hostname)"',
        "wait $pid; rc=$?",
        "while kill -0 $pid 2>/dev/null; do wait $pid; rc=$?; done",
        "kill $watch 2>/dev/null",
        f'q=; [ -f {pid} ] && read -r q _ < {pid}; [ "$q" = "$pid" ] && rm -f {pid}',
        f'if [ -f {stop} ]; then rm -f {stop}; echo "{MARK} stopped-on-request"; fi',
        f'echo "{MARK} exit $rc"',
        "exit $rc",
    ])  # fmt: skip


def stop_script(node: NodePlan, remote_dir: str, grace_s: float = STOP_GRACE_S) -> str:
    """The ``sh`` text (one line) that stops ``node``'s process group: SIGTERM, SIGKILL after ``grace_s``.

    Only a pid file that still names the node (same boot, same start time) is acted on."""
    pid, stop = _files(node, remote_dir)
    tenths = max(1, round(grace_s * 10))
    return _one_line([
        *_helpers(pid, remote_dir),
        f"safe || exit {UNSAFE_PID_FILE}",
        f'if live; then :; else echo "{MARK} not-running"; exit 0; fi',
        f"(umask 077; : > {stop})",
        "sig TERM $p",
        "up() { kill -0 -$p 2>/dev/null || kill -0 $p 2>/dev/null; }",
        "n=0",
        f"while up && [ $n -lt {tenths} ]; do sleep 0.1 2>/dev/null || sleep 1; n=$((n+1)); done",
        f'if up; then sig KILL $p; echo "{MARK} killed $p"; else echo "{MARK} stopped $p"; fi',
    ])  # fmt: skip


def status_script(node: NodePlan, remote_dir: str) -> str:
    """The ``sh`` text (one line) that reports ``running PID`` or ``not-running`` for ``node``."""
    pid, _ = _files(node, remote_dir)
    return _one_line([*_helpers(pid, remote_dir), f"safe || exit {UNSAFE_PID_FILE}",
                      f'if live; then echo "{MARK} running $p"; else echo "{MARK} not-running"; fi'])  # fmt: skip


def ssh_argv(host: str, script: str, ssh_config: str | None = None, tty: bool = False,
             options: Sequence[str] = (), ssh: str = "ssh") -> list[str]:  # fmt: skip
    """The ``ssh`` command running ``script`` with ``/bin/sh`` on ``host``.

    ``tty``: ``-tt`` (a terminal on the host) instead of ``-T``. ``options``: more ``-o`` options,
    given before the defaults :data:`SSH_OPTIONS` (ssh takes an option's first value, so they win)."""
    argv = [ssh] + (["-F", ssh_config] if ssh_config else [])
    for opt in (*options, *SSH_OPTIONS):
        argv += ["-o", opt]
    argv += ["-tt" if tty else "-T", check_host(host, "ssh host"), "exec /bin/sh -c " + login_quote(script)]
    return argv


def login_quote(text: str) -> str:
    """``text`` as one word that sh, bash, dash, csh, tcsh and fish all read back unchanged.

    :func:`shlex.quote` is POSIX only: inside single quotes fish reads ``\\'`` and ``\\\\`` as
    escapes, so a path holding ``\\'`` broke the script there. Here every ``'`` and ``\\`` stands
    outside the quotes, backslash-escaped (the same in every one of those shells), and the rest
    inside single quotes (which none of them expands)."""
    out: list[str] = []
    run: list[str] = []
    for ch in text:
        if ch in "'\\":
            if run:
                out.append("'" + "".join(run) + "'")
                run = []
            out.append("\\" + ch)
        else:
            run.append(ch)
    if run or not out:
        out.append("'" + "".join(run) + "'")
    return "".join(out)


def parse_marker(line: str) -> tuple[str, str] | None:
    """``("started", "123 host")`` for a ``cave-launch: started 123 host`` line, else None."""
    if not line.startswith(MARK):
        return None
    event, _, value = line[len(MARK):].strip().partition(" ")
    return event, value.strip()


def error_line(lines: Sequence[str]) -> str:
    """The last line that reads like an error (``error:``, ``ERROR``, a traceback's last line),
    else the last line, else ``(no output)``; launcher markers are not the node's output."""
    own = [x for x in lines if x.strip() and parse_marker(x) is None]
    for x in reversed(own):
        if _ERROR_RX.search(x):
            return x.strip()
    return f"no error line; last line: {own[-1].strip()}" if own else "(no output)"


def exit_text(rc: int) -> str:
    """``status 1``, ``status 137 (SIGKILL)``."""
    if rc > 128:
        try:
            return f"status {rc} ({signal.Signals(rc - 128).name})"
        except ValueError:
            pass
    return f"status {rc}"


# --- the runner -------------------------------------------------------------------------------


@dataclass
class Node:
    plan: NodePlan
    log: IO[str]
    proc: subprocess.Popen | None = None
    gen: int = 0  # which start the reader lines belong to
    lines: deque = field(default_factory=lambda: deque(maxlen=200))
    pid: str = ""  # the node's pid on its host
    stopping: bool = False
    on_request: bool = False  # ``cave launch stop`` ended it
    restarts: int = 0
    restart_at: float | None = None
    failed: bool = False  # ended in error and not (or no longer) restarted
    active: bool = False  # started and its end not yet handled
    status: int | None = None  # from the script's ``exit`` marker


class Session:
    """Runs the planned nodes over SSH until the master ends or a stop is asked for."""

    def __init__(self, nodes: Sequence[NodePlan], out: Path, ssh_config: str | None, remote_dir: str,
                 restart: bool, max_restarts: int, ssh_options: Sequence[str] = (),
                 console: IO[str] | None = None, ssh: str = "ssh"):  # fmt: skip
        """``ssh``: the ssh client to run (tests give a fake one)."""
        self.out, self.ssh_config, self.remote_dir, self.ssh = out, ssh_config, remote_dir, ssh
        self.restart, self.max_restarts, self.ssh_options = restart, max_restarts, tuple(ssh_options)
        self.console = console or sys.stderr
        self.width = max(len(n.name) for n in nodes)
        self.q: queue.Queue[tuple[str, int, str | None]] = queue.Queue()
        self.nodes = {n.name: Node(n, (out / f"{file_stem(n)}.log").open("a", encoding="utf-8")) for n in nodes}
        self.stop_asked = False
        self.master_done = False
        self.ending = False  # stop_all has begun: nothing is restarted any more

    # -- one node
    def _start(self, node: Node) -> None:
        node.gen += 1
        node.active = True
        node.lines.clear()
        node.pid, node.status, node.on_request, node.restart_at = "", None, False, None
        argv = ssh_argv(node.plan.host, start_script(node.plan, self.remote_dir), self.ssh_config,
                        options=self.ssh_options, ssh=self.ssh)  # fmt: skip
        stamp = datetime.now().isoformat(timespec="seconds")
        node.log.write(f"== {stamp} on {node.plan.host}: {shlex.join(node.plan.argv)}\n")
        node.log.flush()
        try:
            # stdin: a pipe nobody writes to; it ends when this process does, and so does the node
            node.proc = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                         stderr=subprocess.STDOUT, text=True, errors="replace",
                                         start_new_session=True)  # fmt: skip
        except OSError as exc:
            raise LaunchError(f"cannot run {argv[0]}: {exc.strerror or exc} (install openssh-client)") from None
        threading.Thread(target=self._pump, args=(node.plan.name, node.gen, node.proc), daemon=True).start()
        log.info("%s: starting on %s: %s", node.plan.name, node.plan.host, shlex.join(node.plan.argv))

    def _pump(self, name: str, gen: int, proc: subprocess.Popen) -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            self.q.put((name, gen, line.rstrip("\r\n")))
        self.q.put((name, gen, None))

    def _line(self, node: Node, line: str) -> None:
        node.log.write(line + "\n")
        node.log.flush()
        marker = parse_marker(line)
        if marker is None:
            node.lines.append(line)
            print(f"{node.plan.name:<{self.width}} | {line}", file=self.console, flush=True)
            return
        event, value = marker
        if event == "started":
            node.pid, _, machine = value.partition(" ")
            log.info("%s: running on %s as pid %s (hostname %s)", node.plan.name, node.plan.host, node.pid or "?",
                     machine or "?")  # fmt: skip
        elif event == "already-running":
            node.pid = value
            log.error("%s: already running on %s (pid %s); stop it first: cave launch stop %s",
                      node.plan.name, node.plan.host, value, node.plan.name)  # fmt: skip
        elif event == "stopped-on-request":
            node.on_request = True
        elif event == "exit":
            try:
                node.status = int(value)
            except ValueError:
                pass

    def _ended(self, node: Node) -> None:
        assert node.proc is not None
        node.active = False
        if node.proc.stdin is not None:
            node.proc.stdin.close()
        try:
            rc = node.proc.wait(10)
        except subprocess.TimeoutExpired:
            node.proc.kill()
            rc = node.proc.wait(5)
        name, host = node.plan.name, node.plan.host
        if node.on_request or (node.stopping and rc in STOPPED_STATUSES):
            log.info("%s: stopped on %s (%s)", name, host, exit_text(rc))
            if node.plan.kind == "master":
                self.master_done = True
            return
        if rc == 0 and node.status is None:  # a login shell that could not run the script (fish exits 0)
            last = next((x.strip() for x in reversed(node.lines) if x.strip()), "(no output)")
            log.error("%s: the start script did not run on %s (the login shell ended with status 0 before it "
                      "reported): %s", name, host, last)  # fmt: skip
            node.failed = True
            if node.plan.kind == "master":
                self.master_done = True
            return
        if rc == UNSAFE_PID_FILE and node.status is None:  # its pid folder or file refused: a restart cannot help
            log.error("%s: not started on %s: %s", name, host, error_line(node.lines))
            node.failed = True
            if node.plan.kind == "master":
                self.master_done = True
            return
        if rc == 0:
            log.info("%s: ended on %s (status 0)", name, host)
            if node.plan.kind == "master":
                self.master_done = True
            return
        if rc == ALREADY_RUNNING and node.status is None:
            node.failed = True
            if node.plan.kind == "master":
                self.master_done = True
            return
        if node.status is None and rc == SSH_FAILED:
            log.error("%s: ssh to %s failed: %s", name, host, error_line(node.lines))
        else:
            log.error("%s: died on %s (%s, pid %s): %s", name, host, exit_text(rc), node.pid or "?",
                      error_line(node.lines))  # fmt: skip
        if self.restart and node.restarts < self.max_restarts and not (self.stop_asked or self.ending):
            wait = min(RESTART_BACKOFF_S[0] * 2**node.restarts, RESTART_BACKOFF_S[1])
            node.restarts += 1
            node.restart_at = time.monotonic() + wait
            log.info("%s: restarting in %.0f s (restart %d of %d)", name, wait, node.restarts, self.max_restarts)
            return
        node.failed = True
        if self.restart:
            log.error("%s: not restarted again (%d restarts)", name, node.restarts)
        if node.plan.kind == "master":
            self.master_done = True

    def _running(self) -> list[Node]:
        return [n for n in self.nodes.values() if n.proc is not None and n.proc.poll() is None]

    def _active(self) -> list[Node]:
        return [n for n in self.nodes.values() if n.active]

    # -- the whole session
    def run(self) -> int:
        """Start every node, stream their output, restart, and stop them all at the end."""
        old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

        def ask_stop(signum, _frame) -> None:
            self.stop_asked = True
            self.q.put(("", 0, None))

        for s in old:
            signal.signal(s, ask_stop)
        try:
            for node in self.nodes.values():
                self._start(node)
            while not self.stop_asked and not self.master_done and any(
                    n.active or n.restart_at is not None for n in self.nodes.values()
            ):
                self._step()
            if self.stop_asked:
                log.info("stop asked: stopping every node")
        finally:
            self.stop_all()
            for s, handler in old.items():
                signal.signal(s, handler)
            for node in self.nodes.values():
                node.log.close()
        failed = [n.plan.name for n in self.nodes.values() if n.failed]
        if failed:
            log.error("nodes that failed: %s (logs in %s)", ", ".join(failed), self.out)
        return 1 if failed else 0

    def _step(self) -> None:
        due = [n.restart_at for n in self.nodes.values() if n.restart_at is not None]
        timeout = max(0.0, min(due) - time.monotonic()) if due else 1.0
        try:
            name, gen, line = self.q.get(timeout=timeout)
        except queue.Empty:
            now = time.monotonic()
            for node in self.nodes.values():
                if node.restart_at is not None and node.restart_at <= now and not self.stop_asked:
                    self._start(node)
            return
        sender = self.nodes.get(name)
        if sender is None or gen != sender.gen:
            return  # the stop request's wake-up, or a line of a start already replaced
        if line is None:
            self._ended(sender)
        else:
            self._line(sender, line)

    def stop_all(self) -> None:
        """Stop the running nodes (walls first, the tracking server last) and wait for their ends."""
        self.ending = True
        for node in self.nodes.values():
            node.restart_at = None
        running = self._running()
        for node in running:
            node.stopping = True
        order = {"wall": 0, "master": 1, "track": 2}
        for kind in sorted({n.plan.kind for n in running}, key=order.__getitem__):
            group = [n for n in running if n.plan.kind == kind]
            run_scripts([(n.plan, stop_script(n.plan, self.remote_dir)) for n in group], self.ssh_config,
                        self.ssh_options, STOP_GRACE_S + 20, ssh=self.ssh)  # fmt: skip
        deadline = time.monotonic() + STOP_GRACE_S + 5
        while self._active() and time.monotonic() < deadline:
            try:
                name, gen, line = self.q.get(timeout=0.5)
            except queue.Empty:
                continue
            sender = self.nodes.get(name)
            if sender is not None and gen == sender.gen:
                self._ended(sender) if line is None else self._line(sender, line)
        for node in self._active():  # a session that did not end: hang up (the node gets SIGTERM)
            assert node.proc is not None
            node.active = False
            if node.proc.stdin is not None:
                node.proc.stdin.close()
            try:
                node.proc.wait(5)
            except subprocess.TimeoutExpired:
                node.proc.terminate()
                node.proc.wait(10)
            log.warning("%s: its ssh session did not end after the stop; hung up", node.plan.name)


def run_scripts(jobs: Sequence[tuple[NodePlan, str]], ssh_config: str | None, ssh_options: Sequence[str],
                timeout: float, ssh: str = "ssh") -> list[tuple[NodePlan, int, list[str]]]:  # fmt: skip
    """Run one short script per node on its host, all at once: (node, status, output lines)."""
    procs = []
    for node, script in jobs:
        argv = ssh_argv(node.host, script, ssh_config, options=ssh_options, ssh=ssh)
        try:
            procs.append((node, subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                                 stderr=subprocess.STDOUT, text=True, errors="replace")))  # fmt: skip
        except OSError as exc:
            raise LaunchError(f"cannot run {argv[0]}: {exc.strerror or exc} (install openssh-client)") from None
    results = []
    for node, p in procs:
        try:
            out, _ = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            out, _ = p.communicate()
            out += f"\nno answer from {node.host} within {timeout:.0f} s"
        results.append((node, p.returncode, [x.rstrip("\r") for x in out.splitlines()]))
    return results


def report(results: Sequence[tuple[NodePlan, int, list[str]]], stream: IO[str]) -> tuple[int, int]:
    """One line per node (name, host, state); returns (nodes running or stopped, ssh failures)."""
    width = max((len(n.name) for n, _, _ in results), default=4)
    hwidth = max((len(n.host) for n, _, _ in results), default=4)
    good = failures = 0
    for node, rc, lines in results:
        marks = [m for m in map(parse_marker, lines) if m is not None]
        if rc == UNSAFE_PID_FILE and not marks:  # the pid folder or file refused
            failures += 1
            state = error_line(lines)
        elif rc != 0 or not marks:
            failures += 1
            state = f"ssh failed ({exit_text(rc)}): {error_line(lines)}"
        else:
            event, value = marks[-1]
            state = {"running": f"running, pid {value}", "not-running": "not running",
                     "stopped": f"stopped (pid {value})", "killed": f"killed (pid {value}, SIGTERM ignored)"}.get(
                         event, f"{event} {value}")  # fmt: skip
            good += event in ("running", "stopped", "killed")
        print(f"{node.name:<{width}}  {node.host:<{hwidth}}  {state}", file=stream, flush=True)
    return good, failures


# --- command line -----------------------------------------------------------------------------


class _Help(argparse.HelpFormatter):
    """``--help`` with each option's default, where it has one worth showing."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if action.default not in (None, "", [], False, argparse.SUPPRESS) and "default" not in text:
            text += " (default: %(default)s)"
        return text


def parse_args(argv):
    p = argparse.ArgumentParser(
        prog="cave launch",
        description="Start, stop, restart or show the master, the tracking server and every wall of a "
        "walls.yaml on their hosts, over SSH (OpenSSH, BatchMode: your keys, agent and ssh config).",
        formatter_class=_Help,
    )
    p.add_argument("action", nargs="?", default="start", choices=("start", "stop", "restart", "status"),
                   help="start: run every node until the master ends or Ctrl-C (then stop them all); "
                   "stop / status: of nodes left running; restart: stop, then start")  # fmt: skip
    p.add_argument("nodes", nargs="*", help="only these nodes (master, track, wall names); default all")
    p.add_argument("--config", default=str(default_config_path()), help="walls.yaml, read here")
    p.add_argument("--remote-config", help="the walls.yaml path on every host (default: --config's absolute path)")
    cmd = p.add_mutually_exclusive_group()
    cmd.add_argument("--remote-cave", default="cave", help="the cave command on the hosts")
    cmd.add_argument("--python", help="run PYTHON -m tools.cli on the hosts instead of --remote-cave")
    p.add_argument("-F", dest="ssh_config", metavar="FILE", help="ssh configuration file (ssh -F)")
    p.add_argument("-o", dest="ssh_options", action="append", default=[], metavar="OPTION",
                   help="an ssh -o option, e.g. -o ConnectTimeout=3 (repeatable)")  # fmt: skip
    p.add_argument("--master-host", help="ssh host of the master (default: the host of cluster.master)")
    p.add_argument("--tracker-host", help="ssh host of the tracking server (default: the host of tracking.server)")
    p.add_argument("--master-args", default="", metavar="ARGS", help="more options for cave master (one string)")
    p.add_argument("--wall-args", default="", metavar="ARGS", help="more options for every cave wall")
    p.add_argument("--track-args", default="", metavar="ARGS",
                   help="options for cave track; --source is needed (e.g. '--source fastrak --port /dev/ttyUSB0')")  # fmt: skip
    p.add_argument("--restart", action="store_true", help="start a node that dies again")
    p.add_argument("--max-restarts", type=int, default=5, help="with --restart: at most this many per node")
    p.add_argument("--out", help="run folder for the nodes' logs; new or empty (default: ./launch/DATE-TIME)")
    p.add_argument("--remote-dir", default=".cave-launch",
                   help="folder for pid files on every host (relative: in the ssh login's home)")  # fmt: skip
    return p.parse_args(argv)


def _split(text: str, option: str) -> tuple[str, ...]:
    try:
        return tuple(shlex.split(text))
    except ValueError as exc:
        raise LaunchError(f"{option} {text!r}: {exc}") from None


def options(a: argparse.Namespace) -> LaunchOptions:
    remote_config = a.remote_config or str(Path(a.config).resolve())
    remote_cave = (a.python, "-m", "tools.cli") if a.python else _split(a.remote_cave, "--remote-cave")
    if not remote_cave:
        raise LaunchError("--remote-cave is empty")
    return LaunchOptions(remote_config=remote_config, remote_cave=tuple(remote_cave),
                         master_host=a.master_host, tracker_host=a.tracker_host,
                         master_args=_split(a.master_args, "--master-args"),
                         wall_args=_split(a.wall_args, "--wall-args"),
                         track_args=_split(a.track_args, "--track-args"), remote_dir=a.remote_dir)  # fmt: skip


def run_folder(out: str | None) -> Path:
    """A new (or empty) folder for this session's logs."""
    if out is None:
        base = Path("launch") / datetime.now().strftime("%Y%m%d-%H%M%S")
        path, k = base, 1
        while path.exists():
            k += 1
            path = base.with_name(f"{base.name}-{k}")
    else:
        path = Path(out)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise LaunchError(f"--out {path} is a file, not a folder") from None
    except OSError as exc:
        raise LaunchError(f"cannot create --out {path}: {exc.strerror or exc}") from None
    if any(path.iterdir()):
        raise LaunchError(f"--out {path} is not empty; choose another folder for this session's logs")
    return path


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    config = load_config_or_report(a.config)
    if config is None:
        return 2
    try:
        if a.max_restarts < 0:
            raise LaunchError(f"--max-restarts must be 0 or more, got {a.max_restarts}")
        if a.ssh_config and not Path(a.ssh_config).is_file():
            raise LaunchError(f"-F {a.ssh_config}: no such file")
        nodes = plan(config, options(a), a.nodes)
        if a.action in ("stop", "restart"):
            results = run_scripts([(n, stop_script(n, a.remote_dir)) for n in reversed(nodes)], a.ssh_config,
                                  a.ssh_options, STOP_GRACE_S + 20)  # fmt: skip
            _, failures = report(results, sys.stdout)
            if a.action == "stop":
                return 1 if failures else 0
        if a.action == "status":
            results = run_scripts([(n, status_script(n, a.remote_dir)) for n in nodes], a.ssh_config,
                                  a.ssh_options, 30)  # fmt: skip
            running, failures = report(results, sys.stdout)
            return 1 if failures else (0 if running == len(nodes) else 3)
        out = run_folder(a.out)
        (out / "plan.txt").write_text("".join(f"{n.name}\t{n.host}\t{shlex.join(n.argv)}\n" for n in nodes))
        log.info("%d nodes; logs in %s", len(nodes), out)
        return Session(nodes, out, a.ssh_config, a.remote_dir, a.restart, a.max_restarts, a.ssh_options).run()
    except (CaveError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
