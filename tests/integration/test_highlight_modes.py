"""highlight.mode in the renderer and the classification (issue 25, item 3): what each eye's
specular term is computed from, measured on the images.

A flat, very shiny plane (shininess 400) facing the viewer, a point light: each eye sees the
light's mirror highlight where the line from its specular viewpoint S to the light's mirror
image meets the plane. The saturated spot of each eye's image, carried back onto the plane
along that eye's own ray, must sit at the point predicted for the mode's S: the eye itself
(switch, binocular), the eyes' midpoint (zero_disparity) or a point between (microdisparity).
The eyes' spots are 3 cm apart on the plane for binocular, 1.5 cm for microdisparity 0.5, and
together for zero_disparity; one pixel is 0.75 cm there.
"""

from __future__ import annotations

import numpy as np
import pytest

from cave.model.disparity import specular_viewpoint
from cave.model.highlight import classify
from tests.integration import glscene as gs

moderngl = pytest.importorskip("moderngl")
pytestmark = pytest.mark.gl

LEFT, RIGHT = np.array([-0.032, 1.6, 0.5]), np.array([0.032, 1.6, 0.5])
LIGHT = np.array([0.4, 2.0, 0.3])
PLANE_Z = -1.0
RES = (300, 240)  # the 3 m x 2.4 m front wall at z = -1.5: 1 cm per pixel there


def predicted(viewpoint: np.ndarray) -> np.ndarray:
    """Where the mirror highlight seen from ``viewpoint`` lies on the plane."""
    mirror = LIGHT.copy()
    mirror[2] = 2 * PLANE_Z - LIGHT[2]
    t = (PLANE_Z - viewpoint[2]) / (mirror[2] - viewpoint[2])
    return viewpoint + t * (mirror - viewpoint)


def spot_on_plane(image: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """The saturated spot's centroid, carried from the screen back onto the plane along the eye's ray."""
    rows, cols = np.nonzero(image.min(axis=-1) >= 254)
    assert len(rows) >= 3, "no saturated spot"
    x = -1.5 + 3.0 * (cols.mean() + 0.5) / RES[0]
    y = 2.4 * (1.0 - (rows.mean() + 0.5) / RES[1])  # image rows run top to bottom
    on_screen = np.array([x, y, -1.5])
    t = (PLANE_Z - eye[2]) / (on_screen[2] - eye[2])
    return eye + t * (on_screen - eye)


@pytest.mark.parametrize("mode, k", [("switch", 0.5), ("binocular", 0.5), ("microdisparity", 0.5),
                                     ("microdisparity", 0.2), ("zero_disparity", 0.5)])  # fmt: skip
def test_each_eyes_specular_term_is_seen_from_the_modes_viewpoint(ctx, mode, k):
    from wall_node.gl import GLRenderer

    plane = gs.quads([((-1.0, 0.6, PLANE_Z), (2.0, 0.0, 0.0), (0.0, 1.8, 0.0))])
    shiny = {"diffuse": [0.1, 0.1, 0.1], "specular": [1, 1, 1], "shininess": 400}
    cfg = gs.config(resolution=RES, stereo="quad_buffer", lights=[{"position": LIGHT.tolist()}],
                    objects=[{"name": "plane", "mesh": "builtin:sphere", "material": shiny}],
                    highlight={"mode": mode, "microdisparity": k})  # fmt: skip
    items = gs.items_for(cfg, [plane])
    wf = gs.compute(cfg, "front", items, gs.frame(cfg, LEFT, RIGHT, [np.eye(4)]))
    r = GLRenderer(cfg, cfg.wall("front"), items, ctx=ctx)
    r.render(wf)
    found = {}
    for eye, pos in (("left", LEFT), ("right", RIGHT)):
        s = specular_viewpoint(mode, pos, LEFT, RIGHT, k)
        found[eye] = spot_on_plane(r.image(eye), pos)
        assert np.linalg.norm(found[eye][:2] - predicted(s)[:2]) < 0.0075, (eye, found[eye], predicted(s))
        ev = next(e for e in wf.eyes if e.eye == eye)
        assert (ev.specular is None) == (mode in ("switch", "binocular"))
    apart = np.linalg.norm(found["left"][:2] - found["right"][:2])
    expected = np.linalg.norm(predicted(specular_viewpoint(mode, LEFT, LEFT, RIGHT, k))[:2]
                              - predicted(specular_viewpoint(mode, RIGHT, LEFT, RIGHT, k))[:2])  # fmt: skip
    assert abs(apart - expected) < 0.0075, (apart, expected)
    assert ctx.error == "GL_NO_ERROR"
    r.close()


@pytest.mark.parametrize("mode", ["binocular", "zero_disparity", "microdisparity"])
def test_the_classification_uses_the_same_viewpoint(mode):
    cfg = gs.config(stereo="quad_buffer", objects=[{"name": "s", "mesh": "builtin:sphere", "scale": 0.4,
                    "material": {"diffuse": [0.3, 0.3, 0.3], "specular": [1, 1, 1], "shininess": 20}}],
                    lights=[{"position": LIGHT.tolist()}], highlight={"mode": mode})  # fmt: skip
    from wall_node.compute import load_scene

    items = load_scene(cfg)
    model = gs.translate(0.0, 1.5, -0.6, 0.4)
    wf = gs.compute(cfg, "front", items, gs.frame(cfg, LEFT, RIGHT, [model]))
    for ev in wf.eyes:
        s = specular_viewpoint(mode, ev.position, LEFT, RIGHT, cfg.highlight.microdisparity)
        ref = classify(items[0].prepared, model, items[0].spec.material, cfg.scene.lights, s, 1,
                       cfg.highlight.sample_points)  # fmt: skip
        assert ref.highlighted.any()
        np.testing.assert_array_equal(ev.classes[0].highlighted, ref.highlighted)
