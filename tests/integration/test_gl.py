"""The wall renderer on headless EGL (Mesa llvmpipe): exact pixels on tiny framebuffers.

The ``ctx`` fixture (one EGL context per module) is in ``tests/conftest.py``.
"""

import gc
import weakref
from dataclasses import replace

import numpy as np
import pytest

from cave.config import MAX_LIGHTS, ConfigError, Light
from cave.geometry.meshes import make_mesh, sphere
from cave.model.color import darken, rgb_to_hls
from tests.integration import glscene as gs

moderngl = pytest.importorskip("moderngl")
pytestmark = pytest.mark.gl


def renderer(ctx, cfg, wall, items, **kw):
    from wall_node.gl import GLRenderer

    r = GLRenderer(cfg, cfg.wall(wall), items, ctx=ctx, **kw)
    assert ctx.error == "GL_NO_ERROR"
    return r


EMISSIVE = {"diffuse": [0, 0, 0], "specular": [0, 0, 0], "ambient": [1, 1, 1], "shininess": 1}
METAL = {"diffuse": [0.7, 0.7, 0.7], "specular": [1, 1, 1], "shininess": 40}
LIGHT = [{"position": [0.3, 2.6, 0.6]}]


def test_markers_at_the_corners_land_on_the_corner_pixels(ctx):
    cfg = gs.config(
        resolution=(64, 48), objects=[{"name": "m", "mesh": "builtin:cube", "material": EMISSIVE}]
    )
    px, py = 3.0 / 64, 2.4 / 48
    z = -1.5 + 1e-3
    rects = [((-1.5, 0, z), (px, 0, 0), (0, py, 0)), ((1.5 - px, 0, z), (px, 0, 0), (0, py, 0)),
             ((-1.5, 2.4 - py, z), (px, 0, 0), (0, py, 0)), ((1.5 - px, 2.4 - py, z), (px, 0, 0), (0, py, 0))]  # fmt: skip
    items = gs.items_for(cfg, [gs.quads(rects)])
    fr = gs.frame(cfg, (-0.4, 1.3, 0.6), (-0.3, 1.3, 0.6), [np.eye(4)])
    r = renderer(ctx, cfg, "front", items)
    r.render(gs.compute(cfg, "front", items, fr))
    for eye in ("left", "right"):
        img = r.image(eye)[..., 0]
        lit = img > 200
        assert lit[0, 0] and lit[0, -1] and lit[-1, 0] and lit[-1, -1]  # rows top-down
        assert lit.sum() == 4  # exactly one pixel per marker, nothing else
    assert ctx.error == "GL_NO_ERROR"
    r.close()


def test_a_line_across_the_front_left_seam_is_continuous(ctx):
    cfg = gs.config(walls=("left", "front"), resolution=(160, 128),
                    objects=[{"name": "line", "mesh": "builtin:cube", "material": EMISSIVE}])  # fmt: skip
    eye = np.array([0.2, 1.5, 0.3])
    seam = np.array([-1.5, 1.2, -1.5])
    p = eye + 0.6 * (seam - eye)
    d = np.array([-1.0, 0.4, 1.0]) / np.linalg.norm([-1.0, 0.4, 1.0])
    w = np.cross(d, seam - eye)
    w = 0.012 * w / np.linalg.norm(w)  # 2.4 cm wide: more than a pixel (1.9 cm) everywhere
    line = gs.quads([(p - 0.5 * d - w, d, 2 * w)])
    items = gs.items_for(cfg, [line])
    fr = gs.frame(cfg, eye, eye, [np.eye(4)])
    rows = {}
    for wall, edge in (("left", 160.0), ("front", 0.0)):
        r = renderer(ctx, cfg, wall, items)
        r.render(gs.compute(cfg, wall, items, fr))
        img = r.image("left")[..., 0].astype(float)
        near = np.arange(160)[np.abs(np.arange(160) + 0.5 - edge) < 40]
        cols = [c for c in near if img[:, c].sum() > 0]
        assert len(cols) > 20, f"the line does not reach the seam on the {wall} wall"
        centre_rows = [np.average(np.arange(128) + 0.5, weights=img[:, c]) for c in cols]
        slope, offset = np.polyfit(np.array(cols) + 0.5, centre_rows, 1)
        rows[wall] = slope * edge + offset  # where the line meets the shared edge, in pixel rows
        r.close()
    assert abs(rows["left"] - rows["front"]) <= 1.0


def sphere_scene(material=METAL, highlight=None, size=(160, 128)):
    cfg = gs.config(resolution=size, lights=LIGHT, highlight=highlight,
                    objects=[{"name": "ball", "mesh": "builtin:sphere", "material": material}])  # fmt: skip
    mesh = sphere(4)
    items = gs.items_for(cfg, [mesh])
    model = gs.translate(0.0, 1.3, -0.7, 0.35)
    return cfg, items, model


def saturated(img):
    return (img >= 254).all(axis=-1)


def test_saturated_pixels_lie_on_classified_faces(ctx):
    cfg, items, model = sphere_scene(highlight={"darkening": 0.0, "neighbour_rings": 0})
    fr = gs.frame(cfg, (-0.032, 1.55, 0.3), (0.032, 1.55, 0.3), [model])
    wf = gs.compute(cfg, "front", items, fr)
    r = renderer(ctx, cfg, "front", items)
    r.render(wf)
    for ev in wf.eyes:
        sat = saturated(r.image(ev.eye))
        obj, face = r.face_ids(wf, ev.eye)
        assert sat.sum() > 10
        on_faces = face[sat & (obj == 0)]
        highlighted = ev.classes[0].highlighted
        share = highlighted[on_faces].mean()  # saturated pixels on faces classified highlighted
        assert share >= 0.9, share
        visible = set(np.unique(face[obj == 0]))
        classified = set(np.flatnonzero(highlighted)) & visible
        with_sat = set(np.unique(on_faces))
        assert len(classified & with_sat) >= 0.7 * len(classified)  # and most of those faces show it
    r.close()


def test_neighbour_faces_lose_the_configured_lightness_with_hue_and_saturation_held(ctx):
    copper = {"diffuse": [0.8, 0.45, 0.25], "specular": [1.0, 1.0, 1.0], "shininess": 30}
    fraction = 0.2
    cfg, items, model = sphere_scene(copper, highlight={"darkening": fraction, "neighbour_rings": 2})
    cfg0, items0, _ = sphere_scene(copper, highlight={"darkening": 0.0, "neighbour_rings": 2})
    fr = gs.frame(cfg, (-0.032, 1.55, 0.3), (0.032, 1.55, 0.3), [model])
    wf = gs.compute(cfg, "front", items, fr)
    r = renderer(ctx, cfg, "front", items)
    r0 = renderer(ctx, cfg0, "front", items0)
    r.render(wf)
    r0.render(gs.compute(cfg0, "front", items0, fr))
    ev = wf.eyes[0]
    obj, face = r.face_ids(wf, ev.eye)
    neighbour = ev.classes[0].neighbour
    mask = (obj == 0) & neighbour[np.clip(face, 0, None)]
    same = mask  # no MSAA: every pixel is shaded by exactly one face
    assert same.sum() > 50
    dark = r.image(ev.eye)[same] / 255.0
    plain = r0.image(ev.eye)[same] / 255.0
    expected = darken(plain, fraction)
    assert np.abs(dark - expected).max() <= 2.0 / 255.0  # GLSL HLS matches cave.model.color
    h0, h1 = rgb_to_hls(plain), rgb_to_hls(dark)
    assert np.abs(h1[:, 1] - h0[:, 1] * (1 - fraction)).max() <= 2.0 / 255.0
    coloured = (plain.max(axis=1) - plain.min(axis=1)) > 0.1
    dh = np.abs(h1[coloured, 0] - h0[coloured, 0])
    assert np.minimum(dh, 1 - dh).max() < 0.02 and np.abs(h1[coloured, 2] - h0[coloured, 2]).max() < 0.05
    others = (obj == 0) & ~mask & ~ev.classes[0].highlighted[np.clip(face, 0, None)]
    assert np.abs(r.image(ev.eye)[others].astype(int) - r0.image(ev.eye)[others].astype(int)).max() <= 1
    r.close()
    r0.close()


def test_suppressed_eye_has_no_saturated_pixels_and_the_other_does(ctx):
    cfg, items, model = sphere_scene()
    fr = gs.frame(cfg, (-0.032, 1.55, 0.3), (0.032, 1.55, 0.3), [model], suppressed=["left"])
    r = renderer(ctx, cfg, "front", items)
    r.render(gs.compute(cfg, "front", items, fr))
    assert saturated(r.image("left")).sum() == 0
    assert saturated(r.image("right")).sum() > 10
    r.close()


def test_highlight_parallax_between_the_eyes_matches_the_prediction(ctx):
    cfg, items, model = sphere_scene(highlight={"darkening": 0.0}, size=(320, 256))
    sep = 0.064
    left, right = np.array([-sep / 2, 1.55, 0.3]), np.array([sep / 2, 1.55, 0.3])
    fr = gs.frame(cfg, left, right, [model])
    wf = gs.compute(cfg, "front", items, fr)
    r = renderer(ctx, cfg, "front", items)
    r.render(wf)
    measured, predicted = {}, {}
    prepared = items[0].prepared
    for ev in wf.eyes:
        ys, xs = np.nonzero(saturated(r.image(ev.eye)))
        measured[ev.eye] = np.array([xs.mean(), ys.mean()])
        c = prepared.centroids[ev.classes[0].highlighted].mean(axis=0)
        world = model @ np.append(c, 1.0)
        clip = ev.projection @ ev.view @ world
        ndc = clip[:2] / clip[3]
        predicted[ev.eye] = np.array([(ndc[0] + 1) / 2 * 320, (1 - ndc[1]) / 2 * 256])
    disparity = measured["right"] - measured["left"]
    expected = predicted["right"] - predicted["left"]
    assert abs(disparity[0]) > 2  # the eyes really see the highlight in different places
    assert np.abs(disparity - expected).max() <= 2.0
    r.close()


def test_mono_wall_renders_once_and_an_object_outside_is_not_drawn(ctx):
    cfg = gs.config(stereo="mono", lights=LIGHT, objects=[
        {"name": "in", "mesh": "builtin:sphere", "material": METAL},
        {"name": "behind", "mesh": "builtin:sphere", "material": METAL},
    ])  # fmt: skip
    items = gs.items_for(cfg, [sphere(2), sphere(2)])
    models = [gs.translate(0, 1.3, -0.7, 0.3), gs.translate(0, 1.3, 1.2, 0.3)]  # the second behind the viewer
    fr = gs.frame(cfg, (-0.03, 1.55, 0.3), (0.03, 1.55, 0.3), models)
    wf = gs.compute(cfg, "front", items, fr)
    assert [ev.eye for ev in wf.eyes] == ["centre"]
    assert wf.eyes[0].visible == [True, False] and wf.eyes[0].classes[1] is None  # not classified either
    r = renderer(ctx, cfg, "front", items)
    r.render(wf)
    assert r.eye_passes == 1 and list(r.targets) == ["centre"]
    assert r.eye_renderer.draws == {("centre", 0): 1}


def test_matte_object_is_neither_classified_nor_emphasised(ctx):
    matte = {"diffuse": [0.7, 0.7, 0.7], "specular": [0, 0, 0], "shininess": 40}
    cfg, items, model = sphere_scene(matte)
    fr = gs.frame(cfg, (-0.032, 1.55, 0.3), (0.032, 1.55, 0.3), [model])
    wf = gs.compute(cfg, "front", items, fr)
    assert all(ev.classes[0] is None for ev in wf.eyes) and wf.entries == ()
    r = renderer(ctx, cfg, "front", items)
    r.render(wf)
    assert saturated(r.image("left")).sum() == 0 and r.image("left").max() > 100


def test_degenerate_mesh_and_bad_eye_do_not_break_rendering(ctx):
    cfg, _, model = sphere_scene()
    flat = make_mesh([[0, 0, 0], [1, 0, 0], [0.5, 0, 0]], [[0, 1, 2]])  # zero area
    items = gs.items_for(cfg, [flat])
    fr = gs.frame(cfg, (0.0, 1.5, -1.5), (0.0, 1.5, -1.6), [model])  # eyes on and behind the screen
    wf = gs.compute(cfg, "front", items, fr)
    assert wf.kept_frustum and all(np.isfinite(ev.projection).all() for ev in wf.eyes)
    r = renderer(ctx, cfg, "front", items)
    r.render(wf)
    assert ctx.error == "GL_NO_ERROR"


def test_cave_render_writes_every_wall_eye_and_the_preview(tmp_path):
    from PIL import Image

    from tests.integration.helpers import cave

    r = cave("render", "--out", str(tmp_path), "--resolution", "64x48", "--head", "0.1,1.6,0.3")
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in tmp_path.iterdir())
    walls = [f"{w}_{e}.png" for w in ("front", "left", "right") for e in ("left", "right")]
    assert names == sorted(walls + ["preview.png", "preview_right.png"])
    preview = Image.open(tmp_path / "preview.png")
    assert preview.size == (3 * 64 + 2 * 4, round(2.4 * 64 / 3.0))  # true proportions, 4 px gaps
    lit = [np.asarray(Image.open(tmp_path / n)).max() for n in walls]
    assert min(lit) > 100  # the beads show on every wall
    bad = cave("render", "--out", str(tmp_path), "--head", "1,2")
    assert (
        bad.returncode == 2
        and bad.stderr.strip().startswith("error: --head")
        and "Traceback" not in bad.stderr
    )


def test_the_shader_light_arrays_hold_max_lights_and_the_last_light_is_drawn(ctx):
    from wall_node.gl.scene import GLScene

    ring = [{"position": [1.2 * np.cos(a), 1.3 + 1.2 * np.sin(a), 0.6], "intensity": [0.1, 0.1, 0.1]}
            for a in np.linspace(0, 2 * np.pi, MAX_LIGHTS, endpoint=False)]  # fmt: skip
    ring[-1] = {"position": [0.0, 1.3, 0.6], "intensity": [0.6, 0.6, 0.6]}  # the last one faces the ball
    matte = {"diffuse": [0.7, 0.7, 0.7], "specular": [0, 0, 0], "shininess": 40}
    images = []
    for lights in (ring, ring[:-1]):
        cfg = gs.config(lights=lights, objects=[{"name": "ball", "mesh": "builtin:sphere", "material": matte}])
        items = gs.items_for(cfg, [sphere(3)])
        fr = gs.frame(cfg, (-0.03, 1.55, 0.3), (0.03, 1.55, 0.3), [gs.translate(0.0, 1.3, -0.7, 0.35)])
        r = renderer(ctx, cfg, "front", items)
        assert r.eye_renderer.n_lights == len(lights)
        r.render(gs.compute(cfg, "front", items, fr))
        images.append(r.image("left").astype(int))
        r.close()
    assert (images[0] - images[1]).max() > 50  # the MAX_LIGHTS-th light still lights the ball
    scene = GLScene(ctx, items)
    for name in ("plain", "emphasis", "suppress_vertex"):
        assert scene.programs[name]["light_pos"].array_length == MAX_LIGHTS
        assert scene.programs[name]["light_int"].array_length == MAX_LIGHTS
    scene.release()


def test_more_lights_than_the_renderer_draws_are_refused_not_cut(ctx):
    cfg, items, _ = sphere_scene()
    extra = tuple(Light((0.1 * k, 2.0, 0.0), (0.1, 0.1, 0.1)) for k in range(MAX_LIGHTS + 1))
    too_many = replace(cfg, scene=replace(cfg.scene, lights=extra))  # parse_config would refuse it
    with pytest.raises(ConfigError) as exc:
        renderer(ctx, too_many, "front", items)
    assert str(exc.value) == f"scene.lights: {MAX_LIGHTS + 1} lights; the renderer draws at most {MAX_LIGHTS}"


def test_the_parking_framebuffer_is_held_on_its_own_context(ctx):
    from wall_node.gl.context import park, parking

    park(ctx)
    mine = parking(ctx)
    assert mine.ctx is ctx and parking(ctx) is mine and ctx.fbo is mine  # made once, bound
    other = moderngl.create_standalone_context(backend="egl", require=330)
    park(other)
    theirs = parking(other)
    assert theirs.ctx is other and theirs is not mine
    other.release()
    gone = weakref.ref(other)
    del other, theirs
    gc.collect()
    assert gone() is None  # nothing outside a context keeps it, or its framebuffer, alive
    ctx.__enter__()  # make the module's context current again
    target = renderer_target(ctx)
    target.release()  # parks on ctx's own framebuffer, never on the dead context's
    assert ctx.fbo is mine and ctx.error == "GL_NO_ERROR"


def renderer_target(ctx):
    from wall_node.gl.targets import OffscreenTarget

    target = OffscreenTarget(ctx, (4, 3), 0)
    target.begin((1.0, 0.0, 0.0))
    assert (target.read()[..., 0] == 255).all()
    return target


def test_the_wall_command_line_picks_a_png_output_of_its_size_and_pace(ctx, tmp_path):
    from PIL import Image

    from tools.roles import wall_args as parse_args
    from wall_node.gl import PngOutput
    from wall_node.main import make_renderer

    cfg, items, model = sphere_scene()
    a = parse_args(["front", "--headless", "--out", str(tmp_path), "--resolution", "32x24", "--every", "2"])
    r = make_renderer(a, cfg, cfg.wall("front"), items, ctx=ctx)
    assert isinstance(r.output, PngOutput) and r.ctx is ctx
    r.render(gs.compute(cfg, "front", items, gs.frame(cfg, (-0.03, 1.55, 0.3), (0.03, 1.55, 0.3), [model])))
    for number in (4, 5):
        r.present(number)
    names = sorted(p.name for p in (tmp_path / "front").iterdir())
    assert names == ["frame000004_left.png", "frame000004_right.png"]  # 5 is not a multiple of 2
    left = np.asarray(Image.open(tmp_path / "front" / names[0]))
    assert left.shape == (24, 32, 3) and (left == r.image("left")).all()
    r.close()
    bad = parse_args(["front", "--headless", "--resolution", "32by24"])
    with pytest.raises(ValueError, match="--resolution must look like 640x512, got '32by24'"):
        make_renderer(bad, cfg, cfg.wall("front"), items, ctx=ctx)
