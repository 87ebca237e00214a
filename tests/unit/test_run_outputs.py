"""cave run's output folder (empty, --overwrite, the lock) and the reason a child's log gives."""

from __future__ import annotations

import fcntl
from pathlib import Path

from tools.run import LOCK_NAME, MARKER, claim_out
from tools.supervise import exit_line, failure_reason


def test_an_empty_or_new_folder_is_claimed_and_locked(tmp_path):
    lock = claim_out(tmp_path / "new" / "out", overwrite=False)
    assert not isinstance(lock, str), lock
    with lock:
        again = claim_out(tmp_path / "new" / "out", overwrite=True)  # a second run into the same folder
        assert isinstance(again, str) and "another cave run is writing into" in again
        assert str(tmp_path / "new" / "out") in again
    lock = claim_out(tmp_path / "new" / "out", overwrite=False)  # the lock file alone is no content
    assert not isinstance(lock, str), lock
    lock.close()


def test_a_held_lock_is_a_kernel_lock(tmp_path):
    lock = claim_out(tmp_path, overwrite=False)
    assert not isinstance(lock, str)
    with lock, (tmp_path / LOCK_NAME).open("a") as other:
        try:
            fcntl.flock(other, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            held = True
        else:
            held = False
        assert held


def old_run(out: Path) -> None:
    (out / "frames" / "front").mkdir(parents=True)
    (out / "frames" / "front" / "frame000990_left.png").write_bytes(b"old")
    (out / "preview").mkdir()
    (out / "preview" / "frame000990.png").write_bytes(b"old")
    (out / "logs").mkdir()
    (out / "logs" / "frames.jsonl").write_text('{"frame": 1}\n')
    for name in ("stats.json", "preview.gif", "latency.png", "omega.png", "run_config.yaml"):
        (out / name).write_text("old")


def test_a_folder_with_an_old_run_is_refused_without_overwrite(tmp_path):
    old_run(tmp_path)
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    problem = claim_out(tmp_path, overwrite=False)
    assert isinstance(problem, str) and "--overwrite" in problem and str(tmp_path) in problem
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.name != LOCK_NAME) == before


def test_overwrite_moves_every_old_output_aside_and_nothing_else(tmp_path):
    from tools.run import OVERWRITTEN

    old_run(tmp_path)
    (tmp_path / "notes.txt").write_text("mine")
    old = sorted(p.name for p in tmp_path.iterdir() if p.name != "notes.txt")
    lock = claim_out(tmp_path, overwrite=True)
    assert not isinstance(lock, str), lock
    lock.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([LOCK_NAME, MARKER, OVERWRITTEN, "notes.txt"])
    assert sorted(p.name for p in (tmp_path / OVERWRITTEN).iterdir()) == old  # until the run draws a frame


def test_a_file_as_out_is_one_line(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    problem = claim_out(f, overwrite=True)
    assert isinstance(problem, str) and "is a file" in problem and str(f) in problem and f.read_text() == "x"


def test_the_reason_is_the_logs_error_line(tmp_path):
    log = tmp_path / "wall_front.log"
    log.write_text(
        "2026-01-01 10:00:00,000 cave.wall INFO: starting\n"
        "error: wall front: quad_buffer needs a stereo visual; this display offers none\n"
        "\n"
    )
    assert failure_reason(log) == "wall front: quad_buffer needs a stereo visual; this display offers none"
    line = exit_line("wall front", 2, log)
    assert line == (
        "wall front exited with status 2: wall front: quad_buffer needs a stereo visual; this display "
        f"offers none (log: {log})"
    )
    log.write_text(
        "x INFO: a\n2026-01-01 10:00:01,000 cave.master ERROR: cannot open /dev/ttyUSB0\nx INFO: b\n"
    )
    assert failure_reason(log) == "cannot open /dev/ttyUSB0"
    log.write_text('Traceback (most recent call last):\n  File "x", line 1\nRuntimeError: boom\n\n')
    assert failure_reason(log) == "RuntimeError: boom"
    log.write_text("")
    assert (
        failure_reason(log) is None
        and exit_line("master", 1, log) == f"master exited with status 1 (log: {log})"
    )
    assert failure_reason(tmp_path / "missing.log") is None
    log.write_text("error: " + "x" * 1000 + "\n")
    assert len(failure_reason(log) or "") == 300


def test_a_killed_child_gives_no_made_up_reason(tmp_path):
    log = tmp_path / "wall.log"
    log.write_text("error: something from an earlier start\n")
    assert exit_line("wall front", -9, log) == f"wall front exited with status -9 (log: {log})"
