import colorsys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cave.model.color import darken, hls_to_rgb, rgb_to_hls

EDGES = np.array([
    [0, 0, 0], [1, 1, 1], [0.5, 0.5, 0.5], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0],
    [0, 1, 1], [1, 0, 1], [1, 1, 1 - 1e-16], [0.5, 0.5, 0.5 + 1e-15], [1e-300, 0, 0],
    [0.25, 0.75, 0.75], [0.2, 0.2, 0.1], [0.6, 0.6, 0.8],
])  # fmt: skip


def test_matches_colorsys_on_random_and_edge_colours():
    rng = np.random.default_rng(0)
    rgb = np.vstack([rng.random((20000, 3)), EDGES, rng.integers(0, 256, (2000, 3)) / 255.0])
    ours = rgb_to_hls(rgb)
    ref = np.array([colorsys.rgb_to_hls(*c) for c in rgb])
    assert np.abs(ours - ref).max() <= 1e-12
    back = hls_to_rgb(ref)
    ref_back = np.array([colorsys.hls_to_rgb(*c) for c in ref])
    assert np.abs(back - ref_back).max() <= 1e-12
    hls = rng.random((20000, 3))
    assert np.abs(hls_to_rgb(hls) - np.array([colorsys.hls_to_rgb(*c) for c in hls])).max() <= 1e-12


@settings(max_examples=300, deadline=None)
@given(st.tuples(*[st.floats(0, 1)] * 3))
def test_round_trip(rgb):
    assert np.abs(hls_to_rgb(rgb_to_hls(rgb)) - rgb).max() < 1e-12


@settings(max_examples=300, deadline=None)
@given(st.tuples(*[st.floats(0, 1)] * 3), st.floats(0, 0.9))
def test_darken_holds_hue_and_saturation(rgb, fraction):
    rgb = np.array(rgb)
    before = rgb_to_hls(rgb)
    after = rgb_to_hls(darken(rgb, fraction))
    assert after[1] == pytest.approx(before[1] * (1 - fraction), abs=1e-12)
    if rgb.max() - rgb.min() > 1e-6 and after[1] > 1e-9:
        dh = abs(after[0] - before[0])
        assert min(dh, 1 - dh) < 1e-9
        assert after[2] == pytest.approx(before[2], abs=1e-9)


def test_near_grey_stays_grey():
    # colorsys calls (1, 1, 1 - 1e-16) fully saturated; darkened, that would be yellow.
    h, l, s = colorsys.rgb_to_hls(1, 1, 1 - 1e-16)
    assert s == 1.0
    out = darken([1, 1, 1 - 1e-16], 0.2)
    assert np.ptp(out) < 1e-12 and out[0] == pytest.approx(0.8)
    assert np.ptp(darken([0.5, 0.5, 0.5], 0.5)) == 0.0


def test_darken_vectorised_and_validated():
    rgb = np.random.default_rng(1).random((4, 5, 3))
    assert darken(rgb, 0.1).shape == (4, 5, 3)
    assert np.array_equal(darken(rgb, 0.0), np.clip(hls_to_rgb(rgb_to_hls(rgb)), 0, 1))
    with pytest.raises(ValueError):
        darken(rgb, 1.2)
    with pytest.raises(ValueError):
        darken(rgb, np.nan)
    assert np.isfinite(darken([np.nan, 2.0, -1.0], 0.2)).all()
