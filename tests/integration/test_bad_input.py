"""Every command, given a bad path or a bad number, exits 2 with one ``error:`` line naming it.

No traceback anywhere (issue 12): the commands run through the ``cave`` dispatcher in this
process (fast; an exception other than the exit would fail the test with its traceback), and a
few again as real processes. ``cave run``'s own checks of ``--out`` and its numbers live in
tools/run.py and are tested with it; here only what reaches the shared entry points.
"""

from __future__ import annotations

import stat
import subprocess
import sys

import pytest
import yaml

from tests.integration.helpers import ROOT
from tests.timing import scaled
from tools.cli import main as cave_main


@pytest.fixture
def paths(tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder\n")
    folder = tmp_path / "folder"
    folder.mkdir()
    readme_mesh = tmp_path / "readme.obj"
    readme_mesh.write_text((ROOT / "README.md").read_text())
    d = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    d["tracking"]["log"] = str(ROOT / "config" / "demo_tracklog.jsonl")
    d["scene"]["objects"][0]["mesh"] = str(readme_mesh)
    bad_mesh = tmp_path / "bad_mesh.yaml"
    bad_mesh.write_text(yaml.safe_dump(d))
    return {"FILE": str(a_file), "DIR": str(folder), "MISSING": str(tmp_path / "missing" / "x"),
            "UNDERFILE": str(a_file / "sub"), "BADMESH": str(bad_mesh)}  # fmt: skip


#: (arguments, text the error line must hold); FILE, DIR, MISSING, UNDERFILE, BADMESH as above
CASES = [
    # cave master
    ("master --duration 0", "--duration"),
    ("master --duration -3", "--duration"),
    ("master --duration soon", "--duration"),
    ("master --frames 0", "--frames"),
    ("master --speed -1", "--speed"),
    ("master --wait-walls -2", "--wait-walls"),
    ("master --stats DIR", "--stats"),
    ("master --stats MISSING", "--stats"),
    ("master --summary DIR", "--summary"),
    ("master --endpoints UNDERFILE", "--endpoints"),
    ("master --log MISSING", "--log"),
    ("master --config MISSING", "MISSING"),
    ("master --config DIR", "DIR"),
    # cave wall
    ("wall front --every 0", "--every"),
    ("wall front --max-frames -1", "--max-frames"),
    ("wall front --resolution 32by24", "--resolution"),
    ("wall front --resolution 0x24", "--resolution"),
    ("wall front --window-at 10", "--window-at"),
    ("wall front --out FILE", "--out"),
    ("wall front --presented DIR", "--presented"),
    ("wall nosuch", "nosuch"),
    ("wall front --config BADMESH", "readme.obj"),
    # cave track
    ("track --duration 0", "--duration"),
    ("track --duration -3", "--duration"),
    ("track --count 0", "--count"),
    ("track --speed -0.5", "--speed"),
    ("track --baudrate fast", "--baudrate"),
    ("track --record DIR", "--record"),
    ("track --record MISSING", "--record"),
    ("track --log MISSING", "--log"),
    # cave check
    ("check MISSING", "MISSING"),
    ("check DIR", "DIR"),
    ("check BADMESH", "readme.obj"),
    # cave pattern
    ("pattern --out FILE", "--out"),
    ("pattern --wall nosuch --out DIR", "nosuch"),
    ("pattern --window --seconds 0", "--seconds"),
    # cave render
    ("render --out FILE", "--out"),
    ("render --out UNDERFILE", "--out"),
    ("render --out DIR --resolution 3by4", "--resolution"),
    ("render --out DIR --time -1", "--time"),
    ("render --out DIR --msaa 3", "--msaa"),
    ("render --out DIR --resolution 99999x99999", "--resolution"),
    ("render --out DIR --head 1,2", "--head"),
    ("render --out DIR --log MISSING", "--log"),
    ("figures --out DIR --mesh MISSING", "--mesh"),
    ("figures --out DIR --mesh FILE", "--mesh"),
    ("figures --out DIR --mesh FILE --levels 0.1,2", "--levels"),
    # cave keys
    ("keys FILE", "FILE"),
    ("keys UNDERFILE", "FILE"),
    ("keys DIR --config MISSING", "MISSING"),
    # cave bench
    ("bench nosuch", "nosuch"),
    # cave study
    ("study run MISSING --participant P1", "MISSING"),
    ("study run FILE --participant P1", "FILE"),
    ("study run FILE --participant P1 --answers MISSING", "--answers"),
    ("study run FILE --participant P1 --answer-with nosuch", "--answer-with"),
    ("study report MISSING", "MISSING"),
    ("study report FILE", "FILE"),
    ("study report FILE --out FILE", "--out"),
    # cave run: what reaches the shared config loader (its --out and numbers: tools/run.py)
    ("run --config MISSING", "MISSING"),
    ("run --record-session DIR", "--record-session"),
    ("master --record-session UNDERFILE", "--record-session"),
    # --app (cave.app): a module, a file or a class that is not there
    ("run --app no_such_module:App", "no_such_module"),
    ("run --app nowhere/app.py:App", "no file"),
    ("master --app cave.app:Nope", "has no Nope"),
    ("wall front --app cave.app:Event", "is not a cave.app.Application"),
    ("sim --app FILE", "expected MODULE:CLASS"),
    ("sim --config MISSING", "MISSING"),
    ("sim --wall nowhere", "--wall 'nowhere'"),
    ("sim --size 3by4", "--size"),
    ("sim --rate 0", "--rate"),
    ("sim --record UNDERFILE", "--record"),
    # cave view (an extra viewer's view)
    ("view --viewer main", "--out --window"),
    ("view --viewer nobody --out DIR", "--viewer 'nobody'"),
    ("view --viewer main --out DIR --wall nowhere", "--wall 'nowhere'"),
    ("view --viewer main --out FILE", "--out"),
    ("view --viewer main --out DIR --frames 0", "--frames"),
    ("view --viewer main --out DIR --resolution 3by4", "--resolution"),
    ("view --viewer main --out DIR --wait 0", "--wait"),
    ("view --viewer main --out DIR --config MISSING", "MISSING"),
    ("view --viewer main --out DIR --app FILE", "expected MODULE:CLASS"),
    # cave replay
    ("replay MISSING", "MISSING"),
    ("replay DIR", "DIR"),
    ("replay FILE", "not a cave session file"),
    ("replay FILE --config MISSING", "MISSING"),
    ("replay FILE --speed -1", "--speed"),
    ("replay FILE --wait-walls -1", "--wait-walls"),
    ("replay FILE --endpoints UNDERFILE", "--endpoints"),
    ("replay FILE --render FILE", "--render"),
    ("replay FILE --render DIR --every 0", "--every"),
    ("replay FILE --render DIR --resolution 3by4", "--resolution"),
    ("replay FILE --render DIR --video DIR", "--video"),
    ("replay FILE --render DIR --msaa 3", "--msaa"),
    ("replay FILE --video out.mp4", "--video needs --render"),
    ("replay FILE --render DIR --summary out.json", "--summary"),
]


def _argv(text: str, paths: dict) -> list[str]:
    return [paths.get(word, word) for word in text.split()]


def _expect(rc: int, text: str, want: str, paths: dict) -> None:
    assert "Traceback" not in text, text
    errors = [line for line in text.splitlines() if "error:" in line]
    assert rc == 2, f"exit {rc}: {text}"
    assert len(errors) == 1, text
    assert paths.get(want, want) in errors[0], errors[0]


@pytest.mark.parametrize("args, want", CASES, ids=[c[0] for c in CASES])
def test_a_bad_path_or_number_is_one_error_line(args, want, paths, capsys):
    try:
        rc = cave_main(_argv(args, paths))
    except SystemExit as exc:  # argparse refuses the value
        rc = exc.code
    out, err = capsys.readouterr()
    _expect(rc, out + err, want, paths)


@pytest.mark.parametrize("args, want", [("master --stats DIR", "--stats"), ("keys FILE", "FILE"),
                                        ("check BADMESH", "readme.obj")])  # fmt: skip
def test_as_real_processes(args, want, paths):
    p = subprocess.run([sys.executable, "-m", "tools.cli", *_argv(args, paths)], capture_output=True,
                       text=True, timeout=scaled(60), cwd=ROOT)  # fmt: skip
    _expect(p.returncode, p.stdout + p.stderr, want, paths)


@pytest.mark.parametrize("command", ["master", "wall", "track", "check", "render", "keys", "replay", "sim", "view"])
def test_help_shows_the_defaults(command, capsys):
    with pytest.raises(SystemExit) as info:
        cave_main([command, "--help"])
    assert info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: " in text and "walls.yaml" in text


def test_version(capsys):
    import cave

    assert cave_main(["--version"]) == 0
    out = capsys.readouterr().out.strip()
    from importlib import metadata

    try:
        expected = metadata.version("cave-cluster")
    except metadata.PackageNotFoundError:
        expected = cave.__version__
    assert out == f"cave {expected}"


def test_secret_keys_are_readable_by_their_owner_only(tmp_path, capsys):
    assert cave_main(["keys", str(tmp_path / "keys")]) == 0
    secrets = sorted((tmp_path / "keys").rglob("*.key_secret"))
    assert len(secrets) == 5  # the master, the three walls and the monitor (cave view)
    for path in secrets:
        assert stat.S_IMODE(path.stat().st_mode) == 0o600, path


# cave figures: meshes that load but cannot make the figures, and sizes GL cannot render
_TRIANGLE = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"  # flat, facing +z: no highlight from the default head


@pytest.mark.parametrize("mesh, extra, want", [
    (_TRIANGLE, [], "no face of 'm.obj' is highlighted"),  # was: exit 0 and darkening figures of nothing
    (_TRIANGLE, ["--resolution", "99999x99999"], "--resolution: 99999x99999"),  # was: a moderngl traceback
    ("v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", [], "vertex 0 is not finite"),
    ("v 0 0 0\nv 0 0 0\nv 0 0 0\nf 1 2 3\n", [], "no extent"),
])  # fmt: skip
def test_figures_refuse_a_mesh_without_highlight_and_an_impossible_size(tmp_path, capsys, mesh, extra, want):
    (tmp_path / "m.obj").write_text(mesh)
    out = tmp_path / "out"
    rc = cave_main(["figures", "--mesh", str(tmp_path / "m.obj"), "--out", str(out), "--resolution", "64x48", *extra])
    o, e = capsys.readouterr()
    _expect(rc, o + e, want, {})
    assert not out.exists() or not any(out.iterdir())  # nothing half written


def test_figures_help_shows_defaults_as_typed(capsys):
    with pytest.raises(SystemExit):
        cave_main(["figures", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: 640x480)" in text and "(default: 0.1,0.2,0.25)" in text
