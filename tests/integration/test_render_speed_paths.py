"""The renderer's speed paths draw what the plain path draws (headless EGL, Mesa llvmpipe).

Back-face culling of closed meshes, the per-object shader variants and the emphasis buffers
kept between frames must not change a pixel: each test renders both ways and compares, and
checks that the fast path was really taken (fewer fragments, fewer uploads, fewer programs).
"""

import numpy as np
import pytest

from cave.geometry.meshes import load_mesh, make_mesh, sphere
from tests.conftest import shared_mesh
from tests.integration import glscene as gs

moderngl = pytest.importorskip("moderngl")
pytestmark = pytest.mark.gl

METAL = {"diffuse": [0.7, 0.7, 0.7], "specular": [1, 1, 1], "ambient": [0.1, 0.1, 0.1], "shininess": 40}
LIGHT = [{"position": [0.3, 2.6, 0.6]}]
EYES = ((-0.032, 1.55, 0.3), (0.032, 1.55, 0.3))


def scene(mesh, material=METAL, size=(160, 128), msaa=0, lights=LIGHT):
    cfg = gs.config(resolution=size, lights=lights, msaa=msaa,
                    objects=[{"name": "o", "mesh": "builtin:sphere", "material": material}])  # fmt: skip
    return cfg, gs.items_for(cfg, [mesh])


def fitted(mesh, at=(0.0, 1.3, -0.7), size=0.7, rotate_y=0.5, mirror=False):
    """A model matrix putting ``mesh``'s bounding sphere (diameter ``size`` m) at ``at``."""
    centre, radius = mesh.bounding_sphere
    c, s = np.cos(rotate_y), np.sin(rotate_y)
    rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]) * (size / (2 * radius))
    if mirror:
        rot = rot @ np.diag([-1.0, 1.0, 1.0])
    m = np.eye(4)
    m[:3, :3] = rot
    m[:3, 3] = np.asarray(at) - rot @ centre
    return m


def render_both(ctx, cfg, items, model, eyes=EYES):
    """Images (left eye) and samples passed with culling on and off."""
    from wall_node.gl import GLRenderer

    fr = gs.frame(cfg, *eyes, [model])
    wf = gs.compute(cfg, "front", items, fr)
    out = []
    for cull in (True, False):
        r = GLRenderer(cfg, cfg.wall("front"), items, ctx=ctx, cull=cull)
        query = ctx.query(samples=True)
        with query:
            r.render(wf)
        out.append((r.image("left").astype(int), query.samples))
        assert ctx.error == "GL_NO_ERROR"
        r.close()
    return out


def closed(mesh) -> int:
    from wall_node.gl.scene import closed_orientation

    return closed_orientation(mesh.vertices, mesh.faces)


@pytest.mark.parametrize("msaa", [0, 4])
def test_the_cow_culled_looks_the_same_and_draws_fewer_fragments(ctx, msaa):
    cow = load_mesh(str(shared_mesh("cow.obj")))
    assert closed(cow) == 1
    cfg, items = scene(cow, msaa=msaa, size=(320, 256))
    (culled, n_culled), (full, n_full) = render_both(ctx, cfg, items, fitted(cow))
    assert (full != full[0, 0]).any(axis=-1).mean() > 0.04  # the cow is in view
    differ = np.abs(culled - full).max(axis=-1)
    if msaa == 0:
        assert differ.max() <= 1
    else:  # a sample exactly on a silhouette edge belongs to the back face: at most that sample's share
        assert (differ > 1).sum() <= 3 and differ.max() <= 255 // msaa + 1
    assert n_culled < n_full  # back faces drawn before the front ones passed the depth test unculled


def test_the_bunny_has_holes_and_is_drawn_two_sided(ctx):
    bunny = load_mesh(str(shared_mesh("stanford-bunny.obj")))
    assert closed(bunny) == 0
    cfg, items = scene(bunny, size=(320, 256))
    (culled, n_culled), (full, n_full) = render_both(ctx, cfg, items, fitted(bunny))
    assert np.array_equal(culled, full) and n_culled == n_full


def test_an_open_sphere_seen_through_its_hole_shows_its_inside(ctx):
    ball = sphere(3)
    centroids = ball.vertices[ball.faces].mean(axis=1)
    cup = make_mesh(ball.vertices, ball.faces[centroids[:, 2] < 0.5])  # a hole facing +z, the viewer
    assert closed(cup) == 0
    cfg, items = scene(cup)
    model = gs.translate(0.0, 1.3, -0.7, 0.35)
    (culled, _), (full, _) = render_both(ctx, cfg, items, model)
    assert np.array_equal(culled, full)
    centre = full[64, 80]  # through the hole: the inside's far wall, ambient-lit, not the background
    assert (centre != full[0, 0]).any()


@pytest.mark.parametrize("case", ["inward winding", "mirroring model", "eye inside"])
def test_culling_follows_winding_mirrors_and_keeps_the_inside(ctx, case):
    ball = sphere(3)
    model = gs.translate(0.0, 1.3, -0.7, 0.35)
    eyes = EYES
    if case == "inward winding":
        ball = make_mesh(ball.vertices, ball.faces[:, ::-1])
        assert closed(ball) == -1
    elif case == "mirroring model":
        model = fitted(ball, mirror=True)
    else:  # the eye inside a big closed ball: culling would show nothing but the background
        model = gs.translate(0.0, 1.5, 0.3, 0.6)
        eyes = ((-0.032, 1.55, 0.3), (0.032, 1.55, 0.3))
    cfg, items = scene(ball)
    (culled, n_culled), (full, n_full) = render_both(ctx, cfg, items, model, eyes)
    assert (full != full[0, 0]).any(axis=-1).mean() > 0.1 or case == "eye inside"
    assert np.abs(culled - full).max() <= 1
    if case == "eye inside":
        assert (culled != np.array([13, 13, 20])).any(axis=-1).mean() > 0.9  # the inside, not the background
        assert n_culled == n_full
    else:
        assert n_culled < n_full


def test_emphasis_buffers_are_rewritten_only_when_the_classification_changes(ctx):
    from wall_node.gl import GLRenderer

    cfg, items = scene(sphere(4))
    model = gs.translate(0.0, 1.3, -0.7, 0.35)
    r = GLRenderer(cfg, cfg.wall("front"), items, ctx=ctx)
    wf = gs.compute(cfg, "front", items, gs.frame(cfg, *EYES, [model]))
    assert all(ev.classes[0].highlighted.any() for ev in wf.eyes)
    r.render(wf)
    first = {eye: r.image(eye) for eye in ("left", "right")}
    assert r.eye_renderer.uploads == 2  # one per eye
    again = gs.compute(cfg, "front", items, gs.frame(cfg, *EYES, [model]), number=1)  # same classes, new arrays
    r.render(again)
    assert r.eye_renderer.uploads == 2
    assert all(np.array_equal(r.image(eye), first[eye]) for eye in first)
    moved = gs.translate(0.05, 1.3, -0.7, 0.35)
    r.render(gs.compute(cfg, "front", items, gs.frame(cfg, *EYES, [moved]), number=2))
    assert r.eye_renderer.uploads == 4
    fresh = GLRenderer(cfg, cfg.wall("front"), items, ctx=ctx)  # a renderer that never saw the old classes
    fresh.render(gs.compute(cfg, "front", items, gs.frame(cfg, *EYES, [moved]), number=2))
    for eye in first:
        assert np.array_equal(r.image(eye), fresh.image(eye))
    r.close()
    fresh.close()


def test_only_the_variants_the_scene_needs_are_compiled(ctx):
    from wall_node.gl import GLRenderer

    matte = dict(METAL, specular=[0, 0, 0])
    lights = [*LIGHT, {"position": [-0.5, 2.0, 0.8], "intensity": [0.3, 0.3, 0.3]}]
    cfg, items = scene(sphere(3), material=matte, lights=lights)
    r = GLRenderer(cfg, cfg.wall("front"), items, ctx=ctx)
    compiled = r.scene.compiled
    assert all("N_LIGHTS 2" in d and "SHININESS_POSITIVE" in d for d in compiled)
    assert not any("EMPHASIS" in d for d in compiled)  # a matte object is never classified
    assert len(compiled) == 2  # plain and suppressed eye
    r.close()
    cfg, items = scene(sphere(3), material=dict(METAL, shininess=0))
    r = GLRenderer(cfg, cfg.wall("front"), items, ctx=ctx)
    assert len(r.scene.compiled) == 4 and all("SHININESS_ZERO" in d for d in r.scene.compiled)
    r.close()


def test_specialised_variants_shade_as_the_generic_one(ctx, monkeypatch):
    """The constant light loop and shininess test give the pixels of the generic program."""
    from wall_node.gl import GLRenderer
    from wall_node.gl.eye import EyeRenderer
    from wall_node.gl.scene import VARIANTS

    apply = EyeRenderer._apply

    def padded(prog, values):  # the generic program's light arrays hold MAX_LIGHTS lights
        values = dict(values)
        for key in ("light_pos", "light_int"):
            if key in values and prog.get(key, None) is not None:
                values[key] = values[key].ljust(prog[key].array_length * 12, b"\0")
        apply(prog, values)

    monkeypatch.setattr(EyeRenderer, "_apply", staticmethod(padded))

    lights = [*LIGHT, {"position": [-0.5, 2.0, 0.8], "intensity": [0.3, 0.2, 0.1]}]
    for shininess in (0, 40):
        cfg, items = scene(sphere(4), material=dict(METAL, shininess=shininess), lights=lights)
        r = GLRenderer(cfg, cfg.wall("front"), items, ctx=ctx, emphasis=False)
        wf = gs.compute(cfg, "front", items, gs.frame(cfg, *EYES, [gs.translate(0.0, 1.3, -0.7, 0.35)]))
        r.render(wf)
        special = r.image("left").astype(int)
        plain = r.eye_renderer._keys[0]["plain"]
        r.eye_renderer._keys[0]["plain"] = VARIANTS["plain"]  # the generic program, n_lights at run time
        generic_prog = r.scene.program(VARIANTS["plain"])
        generic_prog["n_lights"].value = len(lights)
        r.render(wf)
        generic = r.image("left").astype(int)
        assert plain != VARIANTS["plain"]
        assert (special != special[0, 0]).any(axis=-1).mean() > 0.1
        assert np.abs(special - generic).max() <= 1
        r.close()


def test_a_main_pass_drawn_in_flushed_parts_looks_the_same(ctx, monkeypatch):
    """A mesh of more than ``chunk_faces`` faces is drawn in flushed parts, pixel for pixel as in one draw."""
    from wall_node.gl import GLRenderer
    from wall_node.gl import eye as eye_mod

    flushes = []
    monkeypatch.setattr(eye_mod, "flush", lambda: flushes.append(1))
    mesh = sphere(4)  # 5120 faces
    cfg, items = scene(mesh, msaa=4)
    wf = gs.compute(cfg, "front", items, gs.frame(cfg, *EYES, [fitted(mesh)]))
    images = []
    for chunk in (0, 1000):
        r = GLRenderer(cfg, cfg.wall("front"), items, ctx=ctx)
        from wall_node.host import draw_part_faces, gl_renderer_name

        assert r.eye_renderer.chunk_faces == draw_part_faces(gl_renderer_name(ctx))  # parts as the renderer wants
        r.eye_renderer.chunk_faces = chunk
        flushes.clear()
        r.render(wf)
        images.append(r.image("left").astype(int))
        assert len(flushes) == (0 if chunk == 0 else 2 * 6)  # both eyes, ceil(5120 / 1000) parts each
        assert ctx.error == "GL_NO_ERROR"
        r.close()
    assert (images[0] != images[0][0, 0]).any(axis=-1).mean() > 0.1
    assert np.array_equal(images[0], images[1])


def test_a_deferred_classification_gives_the_same_frame(ctx, monkeypatch):
    """compute(defer=True): classified after the main pass, the same classes, image and READY digest."""
    from wall_node.compute import WallComputer
    from wall_node.gl import GLRenderer
    from wall_node.gl import eye as eye_mod

    order = []
    monkeypatch.setattr(eye_mod, "flush", lambda: order.append("flush"))
    mesh = sphere(4)
    cfg, items = scene(mesh)
    fr = gs.frame(cfg, *EYES, [gs.translate(0.0, 1.3, -0.7, 0.35)])
    eager = WallComputer(cfg, cfg.wall("front"), items).compute(0, fr)
    deferred = WallComputer(cfg, cfg.wall("front"), items).compute(0, fr, defer=True)
    assert all(ev.classes == [None] and set(ev.pending) == {0} for ev in deferred.eyes)
    images = []
    for wf in (eager, deferred):
        r = GLRenderer(cfg, cfg.wall("front"), items, ctx=ctx)
        r.render(wf)
        images.append({eye: r.image(eye) for eye in ("left", "right")})
        r.close()
    assert order == ["flush", "flush"]  # one per eye, before the deferred classification, none for the eager frame
    assert all(not ev.pending for ev in deferred.eyes)
    for a, b in zip(eager.eyes, deferred.eyes):
        assert a.classes[0].highlighted.any()
        assert np.array_equal(a.classes[0].highlighted, b.classes[0].highlighted)
        assert np.array_equal(a.classes[0].neighbour, b.classes[0].neighbour)
    assert all(np.array_equal(images[0][e], images[1][e]) for e in images[0])
    assert deferred.digest == eager.digest
    undrawn = WallComputer(cfg, cfg.wall("front"), items).compute(0, fr, defer=True)  # never rendered
    assert undrawn.entries == eager.entries and all(not ev.pending for ev in undrawn.eyes)


def test_objects_are_drawn_nearest_first_and_look_the_same(ctx, monkeypatch):
    """Front to back (fewer hidden fragments shaded): the same pixels as the configured order."""
    from wall_node.gl import GLRenderer
    from wall_node.gl.eye import EyeRenderer

    mesh = sphere(4)
    objects = [{"name": name, "mesh": "builtin:sphere", "material": METAL} for name in ("far", "near")]
    cfg = gs.config(resolution=(160, 128), lights=LIGHT, objects=objects)
    items = gs.items_for(cfg, [mesh, mesh])
    far, near = gs.translate(0.05, 1.3, -0.9, 0.4), gs.translate(-0.05, 1.4, -0.3, 0.15)  # the near one hides part
    wf = gs.compute(cfg, "front", items, gs.frame(cfg, *EYES, [far, near]))
    orders = []
    order = EyeRenderer._order
    monkeypatch.setattr(EyeRenderer, "_order", lambda self, *a: orders.append(order(self, *a)) or orders[-1])
    images = []
    for front_to_back in (False, True):
        r = GLRenderer(cfg, cfg.wall("front"), items, ctx=ctx)
        r.eye_renderer.front_to_back = front_to_back
        orders.clear()
        r.render(wf)
        assert orders == ([[0, 1], [0, 1]] if not front_to_back else [[1, 0], [1, 0]])  # both eyes
        images.append(r.image("left").astype(int))
        r.close()
    assert len({tuple(c) for c in images[0].reshape(-1, 3)[::7]}) > 20  # both spheres shaded, not a flat image
    assert np.array_equal(images[0], images[1])
