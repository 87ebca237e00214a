"""Crosstalk compensation (cave.projectors.crosstalk): the reference maths, then the GL pass against it.

The leak is simulated with ``perceived`` (what each eye sees through leaky glasses); after
compensation each eye must see its own image on the raised black level, and nothing of the
other eye's.
"""

from __future__ import annotations

import numpy as np
import pytest

from cave.projectors.crosstalk import CrosstalkError, Levels, compensate, levels, perceived, to_linear

RNG = np.random.default_rng(11)
PAIRS = [(0.0, 0.0), (0.02, 0.02), (0.05, 0.1), (0.1, 0.03), (0.3, 0.3), (0.5, 0.5), (0.0, 0.2)]


def random_pair(shape=(24, 32, 3)):
    return RNG.random(shape), RNG.random(shape)


@pytest.mark.parametrize("a,c", PAIRS)
@pytest.mark.parametrize("black", ["worst", "image"])
@pytest.mark.parametrize("gamma", [1.0, 2.2])
def test_each_eye_perceives_its_own_image_on_the_raised_black_and_nothing_of_the_other(a, c, black, gamma):
    left, right = random_pair()
    left[0, 0], right[0, 0] = 0.0, 1.0  # the worst pixels: black under white, both ways
    left[0, 1], right[0, 1] = 1.0, 0.0
    dl, dr = compensate(left, right, a, c, gamma=gamma, black=black)
    assert dl.min() >= 0.0 and dr.min() >= 0.0 and dl.max() <= 1.0 and dr.max() <= 1.0
    pl, pr = perceived(dl, dr, a, c, gamma=gamma)
    lv = levels(a, c) if black == "worst" else levels(a, c, to_linear(left, gamma), to_linear(right, gamma))
    np.testing.assert_allclose(pl, lv.black + lv.gain * to_linear(left, gamma), atol=1e-9)
    np.testing.assert_allclose(pr, lv.black + lv.gain * to_linear(right, gamma), atol=1e-9)


@pytest.mark.parametrize("a,c", PAIRS)
def test_the_black_level_is_raised_just_enough(a, c):
    lv = levels(a, c)
    left, right = np.array([0.0, 1.0]), np.array([1.0, 0.0])
    dl, dr = compensate(left, right, a, c, gamma=1.0)
    if a or c:
        assert min(dl.min(), dr.min()) == pytest.approx(0.0, abs=1e-12)  # some pixel sits at 0 exactly
        assert max(dl.max(), dr.max()) == pytest.approx(1.0, abs=1e-12)  # and some at full
        lower = Levels(lv.black * 0.99, lv.gain)  # any less black and that pixel goes negative
        det = 1 - a * c
        tl, tr = lower.black, lower.black + lower.gain
        assert min((tl - c * tr) / det, (tl - a * tr) / det) < 0
    else:
        assert lv == Levels(0.0, 1.0)
        np.testing.assert_array_equal(dl, left)


def test_symmetric_leak_gives_black_a_and_gain_one_minus_a():
    for a in (0.02, 0.05, 0.1, 0.5):
        lv = levels(a, a)
        assert lv.black == pytest.approx(a) and lv.gain == pytest.approx(1 - a)


def test_image_levels_are_never_more_than_worst_case():
    left, right = random_pair()
    for a, c in PAIRS:
        img = levels(a, c, to_linear(left), to_linear(right))
        worst = levels(a, c)
        assert img.black <= worst.black + 1e-12 and img.gain >= worst.gain - 1e-12


def test_an_image_that_needs_no_raise_gets_none():
    grey = np.full((4, 4), 0.5)
    assert levels(0.05, 0.05, grey, grey).black == 0.0  # 0.5 >= 0.05 * 0.5 everywhere


def test_without_compensation_the_leak_is_the_coefficient_times_the_other_eye():
    left, right = np.zeros((2, 2)), np.ones((2, 2))
    pl, pr = perceived(left, right, 0.1, 0.05, gamma=2.2)
    np.testing.assert_allclose(pl, 0.05)
    np.testing.assert_allclose(pr, 1.0)


def test_uint8_images_are_read_as_display_values():
    left = np.array([[0, 255]], np.uint8)
    dl, _ = compensate(left, left, 0.0, 0.0)
    np.testing.assert_allclose(dl, [[0.0, 1.0]])


@pytest.mark.parametrize(
    "args,text",
    [
        ((0.6, 0.1), "left_into_right"),
        ((0.1, -0.01), "right_into_left"),
        ((float("nan"), 0.1), "left_into_right"),
        (("lots", 0.1), "left_into_right"),
    ],
)
def test_bad_coefficients_are_refused_by_name(args, text):
    with pytest.raises(CrosstalkError, match=text):
        compensate(np.zeros(3), np.zeros(3), *args)


def test_images_of_different_shapes_and_bad_gamma_are_refused():
    with pytest.raises(CrosstalkError, match="shape"):
        compensate(np.zeros((2, 3)), np.zeros((3, 2)), 0.1, 0.1)
    with pytest.raises(CrosstalkError, match="gamma"):
        compensate(np.zeros(3), np.zeros(3), 0.1, 0.1, gamma=0.0)
    with pytest.raises(CrosstalkError, match="black"):
        compensate(np.zeros(3), np.zeros(3), 0.1, 0.1, black="some")


# --------------------------------------------------------------------------------------------
# The GL pass on rendered frames: the paper's suppressed eye, with and without compensation
# --------------------------------------------------------------------------------------------

METAL = {"diffuse": [0.5, 0.5, 0.5], "specular": [1, 1, 1], "shininess": 30}


def rendered(ctx, leak, size=(96, 72)):
    """Raw and displayed eye images of a metal ball whose left eye is suppressed."""
    from dataclasses import replace

    from cave.geometry.meshes import sphere
    from tests.integration import glscene as gs
    from wall_node.gl import GLRenderer, OffscreenOutput

    cfg = gs.config(resolution=size, lights=[{"position": [0.3, 2.6, 0.6]}],
                    objects=[{"name": "ball", "mesh": "builtin:sphere", "material": METAL}])  # fmt: skip
    cfg = replace(cfg, walls=tuple(replace(w, crosstalk=leak) for w in cfg.walls))
    items = gs.items_for(cfg, [sphere(3)])
    fr = gs.frame(cfg, (-0.032, 1.5, 0.3), (0.032, 1.5, 0.3), [gs.translate(0.0, 1.3, -0.7, 0.35)], ["left"])
    wf = gs.compute(cfg, "front", items, fr)
    output = OffscreenOutput(size)
    r = GLRenderer(cfg, cfg.wall("front"), items, ctx=ctx, output=output)
    r.render(wf)
    raw = {e: r.image(e) for e in ("left", "right")}
    shown = {e: t.read() for e, t in output.shown.items()}
    r.close()
    return raw, shown


@pytest.mark.gl
@pytest.mark.parametrize("leak", [(0.05, 0.05), (0.02, 0.1)])
def test_the_gl_pass_matches_the_reference_within_one_level(ctx, leak):
    raw, shown = rendered(ctx, leak)
    dl, dr = compensate(raw["left"], raw["right"], *leak)
    # the reference rounded to bytes, exactly
    np.testing.assert_array_equal(shown["left"], np.round(dl * 255))
    np.testing.assert_array_equal(shown["right"], np.round(dr * 255))
    assert np.abs(shown["left"].astype(int) - raw["left"]).max() > 20  # and it did change the image


@pytest.mark.gl
def test_no_leak_leaves_the_rendered_images_as_they_are(ctx):
    raw, shown = rendered(ctx, (0.0, 0.0))
    for eye in ("left", "right"):
        np.testing.assert_array_equal(shown[eye], raw[eye])


@pytest.mark.gl
@pytest.mark.parametrize("leak", [0.02, 0.05, 0.10])
def test_the_suppressed_eye_sees_the_highlight_through_the_leak_and_not_after_compensation(ctx, leak):
    from cave.projectors.crosstalk import ghost

    raw, shown = rendered(ctx, (leak, leak))
    highlight = raw["right"].min(axis=2) >= 250  # saturated in the eye that has the highlight
    assert highlight.sum() >= 5 and (raw["left"][highlight].max(axis=1) < 250).all()  # the left eye has none
    before = ghost(raw["left"], raw["right"], raw["left"], raw["right"], leak, leak, highlight)
    after = ghost(raw["left"], raw["right"], shown["left"], shown["right"], leak, leak, highlight,
                  black=levels(leak, leak))  # fmt: skip
    assert before == pytest.approx(leak, rel=0.35)  # a leak's worth of the highlight gets through
    assert abs(after) < 0.1 * leak  # compensated: under a tenth of it (8-bit rounding)


@pytest.mark.parametrize("a,c", [(0.05, 0.05), (0.02, 0.1), (0.3, 0.0)])
def test_the_lookup_table_is_the_reference_on_every_byte_pair(a, c):
    from wall_node.gl.crosstalk import table

    lut = table(a, c)
    assert lut.shape == (256, 256, 2) and lut.dtype == np.uint8
    for lb, rb in [(0, 0), (0, 255), (255, 0), (255, 255), (17, 200), (128, 3)]:
        dl, dr = compensate(np.array([lb], np.uint8), np.array([rb], np.uint8), a, c)
        assert tuple(lut[rb, lb]) == (round(dl[0] * 255), round(dr[0] * 255))  # [right byte, left byte]
    assert lut[0, 255, 0] > lut[255, 255, 0] or c == 0  # the left eye is darkened where the right is bright


def _upload(ctx, img):
    from wall_node.gl.targets import OffscreenTarget

    t = OffscreenTarget(ctx, (img.shape[1], img.shape[0]), 0)
    rgba = np.dstack([img, np.full(img.shape[:2], 255, np.uint8)])
    t.texture.write(np.ascontiguousarray(rgba[::-1]).tobytes())
    return t


@pytest.mark.gl
@pytest.mark.parametrize("a,c", [(0.05, 0.05), (0.02, 0.1)])
def test_the_gl_pass_on_every_byte_pair_is_the_reference_for_both_eyes_and_for_one(ctx, a, c):
    from wall_node.gl.crosstalk import CrosstalkPass

    byte = np.arange(256, dtype=np.uint8)
    l, r = np.meshgrid(byte, byte)  # every (left, right) pair once, in each channel, shifted per channel
    left = np.dstack([l, np.roll(l, 7, axis=1), np.roll(l, 101, axis=0)])
    right = np.dstack([r, np.roll(r, 13, axis=0), np.roll(r, 55, axis=1)])
    targets = {"left": _upload(ctx, left), "right": _upload(ctx, right)}
    dl, dr = compensate(left, right, a, c)
    want = {"left": np.round(dl * 255), "right": np.round(dr * 255)}
    xp = CrosstalkPass(ctx, a, c)
    try:
        both = xp.apply(targets, targets)  # one pass, two outputs
        for eye in ("left", "right"):
            np.testing.assert_array_equal(both[eye].read(), want[eye], err_msg=eye)
        for eye in ("right", "left"):  # frame-sequential: one eye shown, the other from the targets
            one = xp.apply({eye: targets[eye]}, targets)
            assert list(one) == [eye]
            np.testing.assert_array_equal(one[eye].read(), want[eye], err_msg=eye)
        np.testing.assert_array_equal(targets["left"].read(), left)  # the rendered images stay as they were
    finally:
        xp.release()
        for t in targets.values():
            t.release()
