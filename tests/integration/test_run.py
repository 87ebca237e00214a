"""``cave run`` as a user runs it: the whole CAVE on this machine from the demo log."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cave.config import load_config
from cave.frame.scene import SceneState
from cave.geometry.poses import eye_positions, gaze_direction, tool_position
from cave.model.switching import EyeSwitch
from cave.wire.tracklog import read_log
from tests.integration.helpers import ROOT, Proc, cave
from tests.timing import scaled

# one xdist worker for the whole file: its module fixture (a whole run) is made once
pytestmark = [pytest.mark.gl, pytest.mark.xdist_group("run")]


def children_of(run_dir: Path) -> list[int]:
    """Live processes whose command line names this run's folder."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            if str(run_dir) in cmd and int(d.name) != os.getpid():
                out.append(int(d.name))
    return out


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    r = cave(
        "run", "--duration", "7", "--resolution", "160x128", "--every", "1", "--out", str(out), timeout=scaled(300)
    )
    return r, out


def test_run_completes_and_every_wall_presented_the_same_frames(run):
    r, out = run
    assert r.returncode == 0, r.stderr + r.stdout
    assert "cave run summary" in r.stdout and "every wall presented the same frames: yes" in r.stdout
    walls = next(line for line in r.stdout.splitlines() if line.strip().startswith("walls"))
    assert "160x128 offscreen" in walls and "walls.yaml: 1400x1120 quad_buffer" in walls  # what was drawn
    presented = {w: [json.loads(x)["frame"] for x in (out / "logs" / f"presented_{w}.jsonl").read_text().splitlines()
                     if "frame" in json.loads(x)] for w in ("left", "front", "right")}  # fmt: skip
    assert presented["left"] == presented["front"] == presented["right"] and len(presented["left"]) > 30
    assert children_of(out) == []


def test_images_stats_and_plots_are_valid(run):
    from PIL import Image

    _, out = run
    stats = json.loads((out / "stats.json").read_text())
    assert stats["frames"] == len(stats["per_frame"]) > 30 and stats["same_frames_on_every_wall"]
    lat = stats["latency_ms"]
    assert 0 <= lat["sample_to_publish"]["p50"] <= lat["sample_to_publish"]["max"]
    assert lat["publish_to_ready"]["p50"] <= lat["publish_to_swap"]["max"]
    for name in ("latency.png", "omega.png", "preview.gif"):
        assert Image.open(out / name).size[0] > 100
    pngs = sorted((out / "frames" / "front").glob("*.png"))
    assert len(pngs) == 2 * stats["frames"]
    assert Image.open(pngs[0]).size == (160, 128)
    assert len(list((out / "preview").glob("*.png"))) == stats["frames"]
    assert stats["per_frame"][0]["publish_t"] >= 0 and stats["first_head_t"] == 0.0  # since the run's start
    assert stats["per_frame"][-1]["publish_t"] < 60


def test_the_gif_plays_in_real_time(run):
    from PIL import Image

    _, out = run
    stats = json.loads((out / "stats.json").read_text())
    t = [r["sample_t"] for r in stats["per_frame"] if r["sample_t"] is not None]
    with Image.open(out / "preview.gif") as gif:
        total = 0
        for k in range(gif.n_frames):
            gif.seek(k)
            total += gif.info["duration"]
    span = t[-1] - t[0]
    assert span > 5 and abs(total / 1000 - span) < 0.05 * span + 0.1  # not 100 ms per picture


def direct_switch_events(config, log, until_rel):
    """cave.model.switching over the log's head samples, the object moved by the wand as in the master."""
    samples, _ = read_log(log)
    scene = SceneState(config.scene)
    h, v = config.highlight, config.viewer
    switch = EyeSwitch(
        h.threshold_omega, h.switch_step, h.omega_min_dt, h.hysteresis, h.whole_steps, h.omega_tau
    )
    t0 = next(s.t for s in samples if s.sensor == "head")
    events, before = [], "none"
    for s in samples:
        if s.t - t0 > until_rel + 1e-9:
            break
        if s.sensor == "wand":
            scene.update_wand(
                tool_position(s.pos, s.quat, config.tracking.wand_to_tip), s.pos, s.quat, s.buttons
            )
            continue
        centre = eye_positions(s.pos, s.quat, v.eye_separation, v.head_to_eyes)["centre"]
        state = switch.update(s.t, centre, gaze_direction(s.quat), scene.objects[0].position)
        if state.suppressed != before:
            events.append((round(s.t - t0, 6), state.suppressed))
            before = state.suppressed
    return events


def test_eye_switch_events_equal_a_direct_evaluation_of_the_log(run):
    _, out = run
    stats = json.loads((out / "stats.json").read_text())
    config = load_config(ROOT / "config" / "walls.yaml")
    span = stats["last_head_t"] - stats["first_head_t"]
    want = direct_switch_events(config, config.tracking.log, span)
    got = [(round(e["t"], 6), e["suppressed"]) for e in stats["switch_events"]]
    assert len(want) >= 2 and [e for _, e in got] == [e for _, e in want]
    assert np.allclose([t for t, _ in got], [t for t, _ in want], atol=1e-6)


def test_highlight_shows_and_the_suppressed_eye_lacks_it(run):
    from PIL import Image

    _, out = run
    stats = json.loads((out / "stats.json").read_text())

    def saturated(wall, frame, eye):
        img = np.asarray(Image.open(out / "frames" / wall / f"frame{frame:06d}_{eye}.png"))
        return int((img >= 250).all(axis=-1).sum())

    switching = [r["frame"] for r in stats["per_frame"] if r["objects"][0]["suppressed"] == "left"]
    calm = [r["frame"] for r in stats["per_frame"] if r["objects"][0]["suppressed"] == "none"]
    assert switching and calm
    walls = ("left", "front", "right")
    for f in switching:
        assert all(saturated(w, f, "left") == 0 for w in walls)  # no highlight for the suppressed eye
        assert sum(saturated(w, f, "right") > 0 for w in walls) >= 2  # the other eye keeps it
    f = calm[len(calm) // 2]
    assert all(saturated(w, f, "left") > 0 and saturated(w, f, "right") > 0 for w in walls)  # on three walls
    # the previews show both eyes, left above right: the suppressed eye is visible there too
    for f in switching[:: max(1, len(switching) // 5)]:
        img = np.asarray(Image.open(out / "preview" / f"frame{f:06d}.png").convert("RGB"))
        half = img.shape[0] // 2
        assert (img[:half] >= 250).all(axis=-1).sum() == 0 and (img[half:] >= 250).all(axis=-1).sum() > 0
    text = run[0].stdout
    assert f"{stats['state_changes']} state changes" in text and "suppression episodes" in text
    episodes, state = 0, {}
    for e in stats["switch_events"]:  # an episode begins where an object's state leaves "none"
        episodes += state.get(e["object"], "none") == "none" and e["suppressed"] != "none"
        state[e["object"]] = e["suppressed"]
    assert sum(stats["blinks"].values()) == episodes >= 1 and episodes < stats["state_changes"]
    assert f"{episodes} suppression episodes" in text


def wall_pid(out: Path, name: str) -> int:
    for pid in children_of(out):
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        if b"wall" in cmd and name.encode() in cmd:
            return pid
    raise AssertionError(f"no wall {name} process")


def started_run(out, *extra):
    proc = subprocess.Popen([sys.executable, "-m", "tools.cli", "run", "--renderer", "null", "--out", str(out), *extra],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    log = out / "logs" / "presented_front.jsonl"
    for _line in proc.stderr:  # progress lines (every 5 s): wait until the walls present frames
        if log.exists() and '"frame"' in log.read_text():
            break
    return proc


def test_a_crashed_wall_is_reported_with_its_status(tmp_path):
    proc = started_run(tmp_path, "--duration", "30")
    os.kill(wall_pid(tmp_path, "front"), signal.SIGKILL)
    _, err = proc.communicate(timeout=scaled(120))
    assert proc.returncode == 1
    assert "error: wall front exited with status -9" in err
    assert children_of(tmp_path) == []


def test_a_crashed_wall_is_restarted_when_asked(tmp_path):
    proc = started_run(tmp_path, "--duration", "8", "--on-crash", "restart")
    os.kill(wall_pid(tmp_path, "front"), signal.SIGKILL)
    out, err = proc.communicate(timeout=scaled(120))
    assert proc.returncode == 0, err
    assert "wall front exited with status -9; restarting it" in err
    assert children_of(tmp_path) == []


def test_a_second_run_into_the_same_folder_is_refused_and_ctrl_c_stops_every_child(tmp_path):
    proc = started_run(tmp_path, "--duration", "60")
    before = (tmp_path / "run_config.yaml").read_text()
    second = cave("run", "--renderer", "null", "--duration", "2", "--overwrite", "--out", str(tmp_path))
    assert second.returncode == 2 and second.stdout == ""
    assert (
        second.stderr.strip()
        == f"error: another cave run is writing into {tmp_path}; wait for it to end or choose another --out"
    )
    assert (tmp_path / "run_config.yaml").read_text() == before  # the first run's outputs are untouched
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=scaled(60))
    assert proc.returncode == 130 and "interrupted" in err
    assert children_of(tmp_path) == []


def test_run_with_a_tracking_server_in_the_loop(tmp_path):
    import yaml

    data = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    data["tracking"]["source"] = "server"
    data["tracking"]["log"] = str(ROOT / "config" / "demo_tracklog.jsonl")
    config = tmp_path / "walls.yaml"
    config.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    r = cave(
        "run",
        "--config",
        str(config),
        "--renderer",
        "null",
        "--duration",
        "3",
        "--out",
        str(out),
        timeout=scaled(120),
    )
    assert r.returncode == 0, r.stderr
    assert "tracking from replay, publishing on tcp://127.0.0.1:" in (out / "logs" / "track.log").read_text()
    stats = json.loads((out / "stats.json").read_text())
    assert stats["frames"] > 10 and stats["latency_ms"]["sample_to_publish"]["n"] > 10
    assert children_of(out) == []


def test_bad_input_is_one_clear_line(tmp_path):
    r = cave("run", "--log", str(tmp_path / "missing.jsonl"), "--out", str(tmp_path / "o1"))
    assert r.returncode == 2 and "Traceback" not in r.stderr and "argument --log: cannot read" in r.stderr
    junk = tmp_path / "junk.jsonl"
    junk.write_bytes(b"\x00\xffnot a tracking log\n")
    r = cave("run", "--log", str(junk), "--out", str(tmp_path / "o2"))
    assert r.returncode == 2 and "Traceback" not in r.stderr and "junk.jsonl:1:" in r.stderr, r.stderr
    for bad_number in (["--duration", "0"], ["--duration", "-3"], ["--frames", "0"], ["--every", "0"],
                       ["--speed", "-1"], ["--resolution", "3by4"]):  # fmt: skip
        r = cave("run", *bad_number, "--out", str(tmp_path / "o3"))
        assert r.returncode == 2 and f"argument {bad_number[0]}:" in r.stderr and "Traceback" not in r.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text("walls: 3\n")
    r = cave("run", "--config", str(bad), "--out", str(tmp_path))
    assert r.returncode == 2 and r.stderr.startswith("error: ")


def old_outputs(out: Path) -> None:
    """What an earlier, longer run left: frames, previews, stats."""
    for n in range(990, 1000):
        (out / "frames" / "front").mkdir(parents=True, exist_ok=True)
        (out / "frames" / "front" / f"frame{n:06d}_left.png").write_bytes(b"old")
        (out / "preview").mkdir(exist_ok=True)
        (out / "preview" / f"frame{n:06d}.png").write_bytes(b"old")
    (out / "stats.json").write_text('{"frames": 999}')


def test_a_folder_with_an_old_run_is_refused_or_overwritten(tmp_path):
    old_outputs(tmp_path)
    r = cave("run", "--renderer", "null", "--duration", "2", "--out", str(tmp_path), timeout=scaled(120))
    assert r.returncode == 2 and "cave run summary" not in r.stdout
    assert r.stderr.startswith(f"error: --out {tmp_path} is not empty") and "--overwrite" in r.stderr
    assert (
        len(r.stderr.strip().splitlines()) == 1 and (tmp_path / "stats.json").read_text() == '{"frames": 999}'
    )
    r = cave(
        "run", "--renderer", "null", "--duration", "2", "--overwrite", "--out", str(tmp_path), timeout=scaled(120)
    )
    assert r.returncode == 0, r.stderr
    assert not (tmp_path / "frames").exists() and not list((tmp_path / "preview").iterdir())
    assert "0 PNG in" in r.stdout and "0 previews" in r.stdout  # nothing of the old run is reported
    stats = json.loads((tmp_path / "stats.json").read_text())
    assert 10 < stats["frames"] < 999


def test_a_report_that_cannot_be_written_fails_the_run(tmp_path, monkeypatch, capsys):
    import tools.report
    from tools.run import main

    def broken(*_a, **_k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(tools.report, "write_report", broken)
    rc = main(["--renderer", "null", "--duration", "1", "--out", str(tmp_path)])
    captured = capsys.readouterr()
    assert rc == 1 and "cave run summary" not in captured.out
    assert (
        f"error: could not write the report into {tmp_path}: [Errno 28] No space left on device"
        in captured.err
    )
    assert children_of(tmp_path) == []


def test_every_failing_wall_is_reported_with_its_reason(tmp_path, display):
    env = dict(os.environ, DISPLAY=display, PYTHONUNBUFFERED="1")
    r = subprocess.run([sys.executable, "-m", "tools.cli", "run", "--window", "--stereo", "quad_buffer",
                        "--resolution", "160x128", "--duration", "5", "--out", str(tmp_path)],
                       cwd=ROOT, capture_output=True, text=True, timeout=scaled(180), env=env)  # fmt: skip
    assert r.returncode == 1, r.stderr
    for wall in ("left", "front", "right"):
        line = next(
            (x for x in r.stderr.splitlines() if x.startswith(f"error: wall {wall} exited with status 2: ")),
            "",
        )
        assert "quad-buffer" in line and f"/logs/wall_{wall}.log)" in line, r.stderr
        assert "quad-buffer" in Path(line.rsplit("(log: ", 1)[1].rstrip(")")).read_text()  # moved, kept
    assert r.stdout == ""  # no frame was drawn: no summary, and nothing left in --out
    assert list(tmp_path.iterdir()) == []
    assert children_of(tmp_path) == []


def test_each_wall_reports_its_gl_renderer_msaa_and_one_blas_thread(run):
    from wall_node.host import is_software

    r, out = run
    line = next(x for x in r.stdout.splitlines() if x.strip().startswith("rendering"))
    for w in ("left", "front", "right"):
        header = json.loads((out / "logs" / f"presented_{w}.jsonl").read_text().splitlines()[0])
        assert "frame" not in header and header["gl_renderer"]
        # the bundled walls.yaml leaves render.msaa unset: cave run's --msaa auto
        assert header["msaa"] == (0 if is_software(header["gl_renderer"]) else 4), header
        assert header["blas_threads"] and set(header["blas_threads"].values()) == {1}, header
        assert f"GL renderer {header['gl_renderer']}, msaa {header['msaa']}" in (
            out / "logs" / f"wall_{w}.log"
        ).read_text()
    assert f"msaa {header['msaa']} ({header['msaa_why']}); BLAS 1 thread" in line


def test_a_wall_started_by_hand_pins_blas_to_one_thread(tmp_path, monkeypatch):
    """A BLAS of 2 threads by the environment: the wall itself brings it to one (threadpoolctl)."""

    presented = tmp_path / "presented.jsonl"
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    wall = Proc("wall", "front", "--renderer", "null", "--presented", str(presented))
    try:
        wall.expect("waiting for the master", timeout=scaled(60))  # the header is written before the wall waits
        header = json.loads(presented.read_text().splitlines()[0])
    finally:
        wall.p.terminate()
        wall.p.wait(scaled(10))
    assert header["blas_threads"] and set(header["blas_threads"].values()) == {1}, header
    assert header["msaa"] is None  # the null renderer draws nothing
