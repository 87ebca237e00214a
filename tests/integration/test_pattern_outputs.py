"""``cave pattern`` on a wall made of projector outputs: each output's view gets its own region's
pattern (pre-warped where the keystone is folded into the projection), and ``--window`` runs on
such a wall under Xvfb (it crashed on the view keys before)."""

from __future__ import annotations

import copy
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml

from cave import projectors as warp
from cave.config import parse_config
from tests.integration.helpers import ROOT
from tests.timing import scaled
from tools import pattern

BASE = yaml.safe_load((ROOT / "config" / "two_projectors.yaml").read_text())
BASE["tracking"]["log"] = str(ROOT / "config" / "demo_tracklog.jsonl")
KEYSTONE = [[0.02, 0.01], [0.99, 0.03], [0.97, 0.99], [0.0, 0.96]]


def small_front(stereo: str = "side_by_side") -> dict:
    data = copy.deepcopy(BASE)
    front = data["walls"][1]
    front.update(stereo=stereo, resolution=[280, 224], window=[0, 0, 320, 128])
    for o, win in zip(front["outputs"], ([0, 0, 160, 128], [160, 0, 160, 128])):
        o["resolution"], o["window"] = [160, 128], win
    front["outputs"][0]["warp"] = KEYSTONE  # no mirror: folded into the projection
    return data


def test_prewarp_puts_each_image_point_where_the_keystone_draws_it():
    h = warp.keystone(KEYSTONE)
    w, hh = 200, 160
    img = np.zeros((hh, w, 3), np.uint8)
    img[40:44, 60:64] = 255  # a block centred on image pixel (62, 42), rows top down
    out = pattern.prewarp(img, warp.output_to_image(h))
    s, t = 62 / w, 1 - 42 / hh
    u, v = warp.apply_homography(h, [s, t])
    rows, cols = np.nonzero(out[..., 0])
    assert abs(cols.mean() + 0.5 - u * w) <= 1.0 and abs(rows.mean() + 0.5 - (1 - v) * hh) <= 1.0
    assert out[0, -1].max() == 0  # outside the keystone's quad: black (UR corner at (0.97, 0.99))


def test_each_output_view_shows_its_own_region_and_a_folded_one_is_prewarped():
    from wall_node.gl.outputs import output_views, view_key

    cfg = parse_config(small_front(), base=ROOT / "config")
    wall = cfg.wall("front")
    plans = warp.plan_outputs(wall)
    views = output_views(plans, {(p.name, e): (80, 128) for p in plans for e in ("left", "right")})
    assert views[view_key("front_a", "left")].folded and not views[view_key("front_b", "left")].folded
    images = pattern.view_images(wall, "grid", views, {p.name: p for p in plans})
    assert set(images) == set(views)
    b = plans[1]
    assert np.array_equal(images[view_key("front_b", "left")],
                          pattern.eye_images(wall, "grid", (80, 128), b.region)["left"])  # fmt: skip
    a = plans[0]
    plain_a = pattern.eye_images(wall, "grid", (80, 128), a.region)["left"]
    assert np.array_equal(images[view_key("front_a", "left")], pattern.prewarp(plain_a, a.to_image))
    assert not np.array_equal(plain_a, images[view_key("front_a", "left")])
    regions = pattern.view_images(wall, "regions", views, {p.name: p for p in plans})
    whole = pattern.eye_images(wall, "regions", (280, 224))["left"]
    # front_b covers x 0.4..1 of the wall: its column 10 (x 0.479) is in the overlap, 60 (x 0.878) is not
    got = regions[view_key("front_b", "left")].astype(int)
    assert np.array_equal(got[64, 10], whole[112, 134]) and np.array_equal(got[64, 60], whole[112, 246])
    assert not np.array_equal(got[64, 10], got[64, 60])


@pytest.mark.gl
def test_cave_pattern_window_runs_on_a_wall_of_outputs(display, tmp_path):
    path = tmp_path / "walls.yaml"
    path.write_text(yaml.safe_dump(small_front()))
    r = subprocess.run([sys.executable, "-m", "tools.cli", "pattern", "--config", str(path), "--wall", "front",
                        "--window", "--seconds", "0.05"], capture_output=True, text=True, timeout=scaled(120),
                       cwd=ROOT, env=dict(os.environ, DISPLAY=display))  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    assert [line.split()[-1] for line in r.stdout.splitlines()] == list(pattern.pt.KINDS)
