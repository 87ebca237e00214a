"""``cave run``'s MSAA per GL backend and the walls' rendering record (issue 15).

``--msaa auto`` lowers the samples on a software GL renderer only; a number or walls.yaml's own
``render.msaa`` is used as given; the report says what each wall used and why.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from cave.config import default_config_path, load_config
from tools.launch import RunOptions, plan
from tools.report import rendering_line
from tools.run import msaa_is_set, parse_args, walls_msaa
from wall_node.host import choose_msaa, is_software

LLVMPIPE = "llvmpipe (LLVM 15.0.6, 256 bits)"
GPU = "NVIDIA H100 80GB HBM3/PCIe/SSE2"


@pytest.mark.parametrize("name", [LLVMPIPE, "softpipe", "Software Rasterizer", "Mesa swrast"])
def test_software_renderers_are_recognised(name):
    assert is_software(name)


@pytest.mark.parametrize("name", [GPU, "AMD Radeon RX 7900 XTX (radeonsi, navi31, LLVM 17)", "Mesa Intel(R) UHD 630"])
def test_gpus_are_not_software(name):
    assert not is_software(name)


def test_auto_lowers_the_samples_only_on_a_software_renderer():
    assert choose_msaa("auto", 4, LLVMPIPE) == (0, "software renderer llvmpipe; walls.yaml: 4")
    samples, why = choose_msaa("auto", 8, GPU)
    assert samples == 8 and "render.msaa" in why


@pytest.mark.parametrize("gl", [LLVMPIPE, GPU])
def test_a_number_or_no_option_is_used_as_given_on_every_renderer(gl):
    assert choose_msaa("2", 4, gl) == (2, "--msaa")
    assert choose_msaa(None, 16, gl) == (16, "render.msaa")


def test_cave_run_passes_auto_unless_walls_yaml_or_the_command_line_sets_msaa(tmp_path):
    bundled = str(default_config_path())
    assert not msaa_is_set(bundled)  # the bundled CAVE leaves it to the backend
    assert walls_msaa(parse_args(["--config", bundled])) == "auto"
    assert walls_msaa(parse_args(["--config", bundled, "--msaa", "4"])) == "4"
    own = tmp_path / "walls.yaml"
    own.write_text(Path(bundled).read_text().replace("  # msaa: null ", "  msaa: 2   "))
    assert load_config(own).render.msaa == 2
    assert msaa_is_set(str(own))
    assert walls_msaa(parse_args(["--config", str(own)])) is None  # render.msaa: 2 as configured
    assert walls_msaa(parse_args(["--config", str(own), "--msaa", "0"])) == "0"


def test_the_plan_gives_each_gl_wall_the_run_msaa(tmp_path):
    config = load_config(default_config_path())
    for msaa in ("auto", "0", None):
        p = plan(config, tmp_path / "run.yaml", RunOptions(out=tmp_path, msaa=msaa))
        for child in p.children:
            argv = list(child.argv)
            if msaa is None:
                assert "--msaa" not in argv
            else:
                assert argv[argv.index("--msaa") + 1] == msaa
    null = plan(config, tmp_path / "run.yaml", RunOptions(out=tmp_path, msaa="auto", renderer="null"))
    assert all("--msaa" not in c.argv for c in null.children)


def test_the_rendering_line_says_samples_reason_and_blas_threads_per_group():
    same = {"gl_renderer": LLVMPIPE, "msaa": 0, "msaa_why": "software renderer llvmpipe; walls.yaml: 4",
            "blas_threads": {"openblas": 1}}  # fmt: skip
    assert rendering_line({"left": same, "front": same}) == (
        "msaa 0 (software renderer llvmpipe; walls.yaml: 4); BLAS 1 thread"
    )
    other = dict(same, msaa=4, msaa_why="--msaa", blas_threads={})
    line = rendering_line({"left": same, "front": other})
    assert line == ("left: msaa 0 (software renderer llvmpipe; walls.yaml: 4); BLAS 1 thread; "
                    "front: msaa 4 (--msaa); BLAS threads not pinned")  # fmt: skip
    assert rendering_line({}) == "not reported"


def test_an_unset_msaa_stays_unset_in_the_config_and_its_dump(tmp_path, capsys):
    """``cave check --dump`` writes what walls.yaml says: no invented ``msaa: 4`` (issue 21.11)."""
    import yaml

    from cave.config import dump_config, parse_config
    from tools.check import main as check

    bundled = default_config_path()
    config = load_config(bundled)
    assert config.render.msaa is None  # unset: the wall's choice (wall_node.host)
    assert check(["--dump", str(bundled)]) == 0
    dumped = yaml.safe_load(capsys.readouterr().out)
    assert "msaa" not in dumped["render"]
    assert parse_config(dumped, tmp_path, "dump").render.msaa is None  # and it reads back unset
    own = tmp_path / "walls.yaml"
    own.write_text(bundled.read_text().replace("  # msaa: null ", "  msaa: 4   "))
    assert yaml.safe_load(dump_config(load_config(own)))["render"]["msaa"] == 4  # set: written


def test_replay_render_and_cave_run_walls_take_the_same_msaa(tmp_path):
    """One policy: what cave run passes its walls is what cave replay --render uses (issue 21.11)."""
    from tools.replay import parse_args as replay_args
    from wall_node.host import wall_msaa_option

    session = tmp_path / "session.jsonl"
    session.write_text("")
    for text, option in (("  # msaa: null ", None), ("  msaa: 2   ", None), ("  msaa: 2   ", "8")):
        own = tmp_path / "walls.yaml"
        own.write_text(Path(default_config_path()).read_text().replace("  # msaa: null ", text))
        config = load_config(own)
        run = walls_msaa(parse_args(["--config", str(own)] + (["--msaa", option] if option else [])))
        a = replay_args([str(session), "--render", str(tmp_path / "r")] + (["--msaa", option] if option else []))
        replay = wall_msaa_option(a.msaa, config.render.msaa is not None)
        assert run == replay
        for gl in (LLVMPIPE, GPU):
            assert choose_msaa(run, config.render.msaa, gl) == choose_msaa(replay, config.render.msaa, gl)


def test_the_main_pass_is_drawn_in_parts_on_a_software_rasteriser_and_at_once_on_a_gpu():
    from wall_node.host import SOFTWARE_PART_FACES, draw_part_faces

    assert draw_part_faces("llvmpipe (LLVM 15.0.6, 256 bits)") == SOFTWARE_PART_FACES == 8192
    assert draw_part_faces("softpipe") == SOFTWARE_PART_FACES
    assert draw_part_faces("NVIDIA H100 80GB HBM3/PCIe/SSE2") == 0
    assert draw_part_faces("AMD Radeon RX 7900 XTX (radeonsi, navi31, LLVM 15.0.7, DRM 3.54)") == 0
    assert draw_part_faces("unknown") == 0
