"""GPU classification (``highlight.classify: gpu``) against a dense cpu reference, on the cow.

The reference: :func:`cave.model.highlight.classify` at ``grid:16`` (256 points per face), restricted to
the faces the face-id image shows. Tolerances (measured on three heads at 320 x 256 on the 3 m
front wall): at 4x supersampling the GPU misses at most 30 % of the reference faces (faces
whose saturated spot is hidden or thinner than a sample) and adds at most two (a spot between
the grid points); at the display's own resolution it never highlights a face the image does not
show, and never one without a saturated grid:32 point but two.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from cave.config import ConfigError
from cave.geometry.meshes import load_mesh
from cave.model.highlight import classify, expand_rings
from cave.wire.protocol import Ready
from master.barrier import Barrier
from tests.integration import glscene as gs

moderngl = pytest.importorskip("moderngl")
pytestmark = pytest.mark.gl

COW = Path(__file__).resolve().parents[3] / "shared" / "data" / "cow.obj"
MODEL = gs.translate(0.0, 1.3, -0.5, 0.12)  # the cow about 1.25 m long, in front of the front wall
HEADS = [(0.0, 1.5, 0.6), (0.5, 1.7, 0.2), (-0.6, 1.2, 0.4)]
SIDE_HEAD = (0.9, 1.5, 0.2)  # sees the cow through the front and the left wall
DARK_METAL = {"diffuse": [0.3, 0.3, 0.3], "specular": [1, 1, 1], "shininess": 60}
RES = (320, 256)


@pytest.fixture(scope="module")
def cow():
    if not COW.exists():
        pytest.fail(f"the test cow is missing: {COW}")
    return load_mesh(str(COW))


def setup(cow, coverage="visible", walls=("front",), classify_mode="gpu"):
    cfg = gs.config(walls=walls, resolution=RES, stereo="mono",
                    objects=[{"name": "cow", "mesh": str(COW), "material": DARK_METAL}],
                    lights=[{"position": [0.3, 2.6, 0.6]}],
                    highlight={"classify": classify_mode, "coverage": coverage})  # fmt: skip
    return cfg, gs.items_for(cfg, [cow])


def needs_ssbo(ctx):
    from wall_node.gl.classify import gpu_classify_supported

    if not gpu_classify_supported(ctx):
        pytest.skip(f"this GL ({ctx.version_code}) has no shader storage buffers")


def renderer(ctx, cfg, wall, items):
    from wall_node.gl import GLRenderer

    return GLRenderer(cfg, cfg.wall(wall), items, ctx=ctx)


def visible_faces(r, wf, n):
    obj, face = r.face_ids(wf, "centre")
    seen = np.zeros(n, dtype=bool)
    seen[face[obj == 0]] = True
    return seen


def reference(items, cfg, eye, samples="grid:16"):
    return classify(items[0].prepared, MODEL, items[0].spec.material, cfg.scene.lights, eye, 1, samples).highlighted


@pytest.mark.parametrize("head", HEADS)
def test_gpu_visible_agrees_with_a_dense_cpu_reference_on_the_visible_faces(ctx, cow, head):
    needs_ssbo(ctx)
    from wall_node.gl.classify import GPUClassifier

    cfg, items = setup(cow)
    wf = gs.compute(cfg, "front", items, gs.frame(cfg, head, head, [MODEL]))
    ev = wf.eyes[0]
    assert ev.gpu == [True] and ev.classes == [None]  # left for the renderer
    r = renderer(ctx, cfg, "front", items)
    r.render(wf)
    got = ev.classes[0]
    seen = visible_faces(r, wf, len(cow.faces))
    ref = reference(items, cfg, ev.position) & seen
    assert ref.sum() >= 15  # the head sees a real highlight
    assert not (got.highlighted & ~seen).any()  # only faces the eye sees
    assert (got.highlighted & ~reference(items, cfg, ev.position, "grid:32")).sum() <= 2
    assert got.highlighted.sum() >= 0.35 * ref.sum()
    np.testing.assert_array_equal(got.neighbour, expand_rings(items[0].prepared.adjacency, got.highlighted, 1))
    fine = GPUClassifier(ctx, cfg, items, supersample=4)
    dense = fine.highlighted(wf, ev, RES)[0]
    fine.release()
    missed, added = (ref & ~dense).sum(), (dense & ~ref).sum()
    assert missed <= 0.3 * ref.sum() and added <= 2, (missed, added, ref.sum())
    assert ctx.error == "GL_NO_ERROR"
    r.close()


def test_gpu_all_adds_the_cpu_pass_and_its_digest_is_the_same_on_every_wall(ctx, cow):
    needs_ssbo(ctx)
    cfg, items = setup(cow, "all", walls=("front", "left"))
    head = SIDE_HEAD
    fr = gs.frame(cfg, head, head, [MODEL])
    cpu = classify(items[0].prepared, MODEL, items[0].spec.material, cfg.scene.lights, np.array(head), 1)
    barrier = Barrier(["front", "left"], timeout_s=1.0)
    barrier.open(0, 0.0)
    for wall in ("front", "left"):
        wf = gs.compute(cfg, wall, items, fr)
        ev = wf.eyes[0]
        np.testing.assert_array_equal(ev.classes[0].highlighted, cpu.highlighted)  # before the GPU: the cpu pass
        r = renderer(ctx, cfg, wall, items)
        r.render(wf)
        got = ev.classes[0].highlighted
        assert (got & cpu.highlighted).sum() == cpu.highlighted.sum()  # the cpu pass is kept ...
        if wall == "front":
            seen = visible_faces(r, wf, len(cow.faces))
            assert (got & ~cpu.highlighted).any() and not (got & ~cpu.highlighted & ~seen).any()  # ... plus seen
        assert wf.entries == ((0, 2, cpu.digest()),)  # only the deterministic part is compared
        barrier.ready(0, Ready(wall, wf.digest, 1.0, wf.entries), 0.001)
        r.close()
    assert barrier.close(0.002).divergence == []


def test_gpu_visible_sends_no_digest_entry_and_the_barrier_sees_no_mismatch(ctx, cow):
    needs_ssbo(ctx)
    cfg, items = setup(cow, "visible", walls=("front", "left"))
    head = SIDE_HEAD
    fr = gs.frame(cfg, head, head, [MODEL])
    flags = []
    for wall in ("front", "left"):
        wf = gs.compute(cfg, wall, items, fr)
        r = renderer(ctx, cfg, wall, items)
        r.render(wf)
        flags.append(wf.eyes[0].classes[0].highlighted)
        assert wf.entries == ()
        r.close()
    assert not np.array_equal(flags[0], flags[1])  # each wall classifies what it shows


def test_without_shader_storage_buffers_it_says_so_once_and_classifies_on_the_cpu(ctx, cow, monkeypatch, caplog):
    import wall_node.gl.classify as gpu_classify

    monkeypatch.setattr(gpu_classify, "REQUIRED_GL", 990)  # this GL is "too old"
    cfg, items = setup(cow)
    with caplog.at_level(logging.WARNING, logger="wall_node.gl.classify"):
        r = renderer(ctx, cfg, "front", items)
        for k, head in enumerate(HEADS):
            wf = gs.compute(cfg, "front", items, gs.frame(cfg, head, head, [MODEL]), number=k)
            r.render(wf)
            cpu = classify(items[0].prepared, MODEL, items[0].spec.material, cfg.scene.lights, np.array(head), 1)
            np.testing.assert_array_equal(wf.eyes[0].classes[0].highlighted, cpu.highlighted)
            np.testing.assert_array_equal(wf.eyes[0].classes[0].neighbour, cpu.neighbour)
    lines = [rec.getMessage() for rec in caplog.records if rec.name == "wall_node.gl.classify"]
    assert len(lines) == 1 and "shader storage buffers need 9.9" in lines[0] and "on the cpu" in lines[0]
    assert r.classifier.gpu is None
    r.close()


def test_cpu_mode_is_untouched_by_the_gpu_classifier(ctx, cow):
    cfg, items = setup(cow, classify_mode="cpu")
    head = HEADS[0]
    wf = gs.compute(cfg, "front", items, gs.frame(cfg, head, head, [MODEL]))
    before = wf.eyes[0].classes[0]
    r = renderer(ctx, cfg, "front", items)
    assert r.classifier is None
    r.render(wf)
    assert wf.eyes[0].classes[0] is before and wf.entries == ((0, 2, before.digest()),)
    r.close()


def test_the_config_takes_grid_k_and_the_classify_keys_and_refuses_the_rest(cow):
    for k in (1, 4, 16):
        assert gs.config(highlight={"sample_points": f"grid:{k}"}).highlight.sample_points == f"grid:{k}"
    cfg = gs.config(highlight={"classify": "gpu", "coverage": "all"})
    assert (cfg.highlight.classify, cfg.highlight.coverage) == ("gpu", "all")
    for key, bad in (("sample_points", "grid:17"), ("sample_points", "grid:0"), ("classify", "GPU"),
                     ("coverage", "everything")):  # fmt: skip
        with pytest.raises(ConfigError, match=f"highlight.{key}: expected one of"):
            gs.config(highlight={key: bad})


def test_with_msaa_a_face_that_covers_samples_but_no_pixel_centre_is_classified(ctx):
    """A sliver 0.3 px high lying between the pixel centres of one row, on the front wall's
    plane, in a material that saturates everywhere (ambient 1): without MSAA no fragment of it
    exists; with the display's 4 samples (render.msaa: 4) it covers samples, the display shows it,
    and the classifier must flag both its faces (issue 23: 0 displayed saturated samples missed)."""
    needs_ssbo(ctx)
    from wall_node.gl.classify import GPUClassifier

    w, h = RES
    px, py = 3.0 / w, 2.4 / h  # the 3 m x 2.4 m front wall at z = -1.5, pixel size in metres
    row = 20
    sliver = gs.quads([((-1.5 + 10 * px, (row + 0.1) * py, -1.5), (40 * px, 0, 0), (0, 0.3 * py, 0))])
    glowing = {"diffuse": [0.2, 0.2, 0.2], "specular": [1, 1, 1], "ambient": [1, 1, 1], "shininess": 10}
    head = (0.0, 1.2, 0.0)
    for msaa, flagged in ((0, 0), (4, 2)):
        cfg = gs.config(resolution=RES, stereo="mono", msaa=msaa, highlight={"classify": "gpu"},
                        objects=[{"name": "s", "mesh": "builtin:sphere", "material": glowing}])  # fmt: skip
        items = gs.items_for(cfg, [sliver])
        wf = gs.compute(cfg, "front", items, gs.frame(cfg, head, head, [np.eye(4)]))
        ev = wf.eyes[0]
        assert ev.visible == [True] and ev.gpu == [True]
        gpu = GPUClassifier(ctx, cfg, items, samples=msaa)
        got = gpu.highlighted(wf, ev, RES)[0]
        gpu.release()
        assert int(got.sum()) == flagged, (msaa, got)
        r = renderer(ctx, cfg, "front", items)  # the wall's own renderer passes its samples on
        r.render(wf)
        assert int(ev.classes[0].highlighted.sum()) == flagged, msaa
        r.close()
    assert ctx.error == "GL_NO_ERROR"


#: where a 4x pattern may put its samples in a pixel (fractions from the lower-left corner): the
#: standard rotated grid, read with y up or with y down
FOUR_X = [(0.375, 0.125), (0.875, 0.375), (0.125, 0.625), (0.625, 0.875),
          (0.375, 0.875), (0.875, 0.625), (0.125, 0.375), (0.625, 0.125)]  # fmt: skip


def test_with_msaa_a_spot_that_saturates_at_a_sample_but_not_at_the_pixel_centre_is_classified(ctx):
    """A headlit plane on the front wall's plane, shininess 500: only a disk of about 0.15 px
    around the foot of the eye's perpendicular saturates. With the foot on a candidate sample
    position no pixel centre saturates (the nearest is 0.39 px away), so without MSAA nothing is
    flagged; with 4 samples the sample at the foot saturates (``interpolateAtSample``) for the
    candidates that are the GL's own sample positions."""
    needs_ssbo(ctx)
    from wall_node.gl.classify import GPUClassifier

    res = (16, 12)
    px, py = 3.0 / res[0], 2.4 / res[1]  # 0.1875 m x 0.2 m pixels
    plane = gs.quads([((-1.5 + 6 * px, 4 * py, -1.5), (4 * px, 0, 0), (0, 4 * py, 0))])
    metal = {"diffuse": [0.3, 0.3, 0.3], "specular": [1, 1, 1], "shininess": 500}
    flagged = {0: 0, 4: 0}
    for fx, fy in FOUR_X:
        foot = (-1.5 + (8 + fx) * px, (6 + fy) * py)
        head = (*foot, 0.0)
        for msaa in (0, 4):
            cfg = gs.config(resolution=res, stereo="mono", msaa=msaa, highlight={"classify": "gpu"},
                            lights=[{"position": list(head)}],
                            objects=[{"name": "p", "mesh": "builtin:sphere", "material": metal}])  # fmt: skip
            items = gs.items_for(cfg, [plane])
            wf = gs.compute(cfg, "front", items, gs.frame(cfg, head, head, [np.eye(4)]))
            gpu = GPUClassifier(ctx, cfg, items, samples=msaa)
            flagged[msaa] += int(gpu.highlighted(wf, wf.eyes[0], res)[0].any())
            gpu.release()
    assert flagged[0] == 0  # no pixel centre saturates
    assert flagged[4] >= 4, flagged  # the GL's four sample positions are among the candidates
    assert ctx.error == "GL_NO_ERROR"
