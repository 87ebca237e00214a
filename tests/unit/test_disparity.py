"""highlight.mode (cave.model.disparity): where each eye's specular term is computed from, and
which mode suppresses an eye."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cave.model.disparity import MODES, specular_viewpoint, suppresses
from cave.model.switching import EyeSwitch

LEFT, RIGHT = np.array([-0.032, 1.6, 0.4]), np.array([0.032, 1.6, 0.4])


def test_each_mode_says_where_each_eyes_specular_term_comes_from():
    mid = (LEFT + RIGHT) / 2
    for eye in (LEFT, RIGHT):
        assert np.array_equal(specular_viewpoint("switch", eye, LEFT, RIGHT), eye)
        assert np.array_equal(specular_viewpoint("binocular", eye, LEFT, RIGHT), eye)
        assert np.allclose(specular_viewpoint("zero_disparity", eye, LEFT, RIGHT), mid)
        assert np.allclose(specular_viewpoint("microdisparity", eye, LEFT, RIGHT, 0.25), mid + 0.25 * (eye - mid))
    assert np.allclose(specular_viewpoint("microdisparity", LEFT, LEFT, RIGHT, 1.0), LEFT)
    assert np.allclose(specular_viewpoint("microdisparity", LEFT, LEFT, RIGHT, 0.0), mid)
    with pytest.raises(ValueError, match="unknown highlight.mode 'mirror'"):
        specular_viewpoint("mirror", LEFT, LEFT, RIGHT)


def test_only_the_papers_mode_draws_an_eye_without_the_highlight():
    assert [m for m in MODES if suppresses(m)] == ["switch"]
    fast = []
    for suppress in (True, False):
        s = EyeSwitch(suppress=suppress)
        states = [s.update(0.01 * k, (0.0, 1.6, 0.5), (0.0, 0.0, -1.0), (math.sin(0.12 * k), 1.6, 0.5 - math.cos(0.12 * k)))
                  for k in range(60)]  # fmt: skip
        fast.append(states)
    assert any(st.suppressed != "none" for st in fast[0])  # 12 rad/s about the head: the paper switches
    assert all(st.suppressed == "none" for st in fast[1])  # the rivals never suppress ...
    assert [st.switching for st in fast[0]] == [st.switching for st in fast[1]]  # ... but omega is followed alike


def test_the_mode_is_a_study_factor_and_old_designs_keep_their_digest():
    from cave.config import default_config_path, load_config
    from cave.study import condition_config, factors_of, parse_study

    base = {"kind": "cave study", "version": 1, "name": "m", "objects": {"C": {"mesh": "builtin:torus"}},
            "questions": [{"id": "q", "text": "Metallic?", "scale": "1-7"}]}  # fmt: skip
    study = parse_study({**base, "conditions": {"object": ["C"], "mode": ["switch", "binocular", "zero_disparity"]}})
    assert [c.id for c in study.conditions] == ["switch", "binocular", "zero_disparity"]
    config = load_config(default_config_path())
    for c in study.conditions:
        assert condition_config(config, study, c).highlight.mode == c.mode
        assert factors_of(study, c)["mode"] == c.mode
    plain = parse_study({**base, "conditions": {"object": ["C"]}})
    # the digest of a design without the factor is what it was before the factor existed
    import dataclasses
    import hashlib
    import json

    old = json.dumps([1, [dataclasses.astuple(c)[:-1] for c in plain.conditions], [("q", "score", 1, 7)]])
    assert plain.digest == hashlib.sha256(old.encode()).hexdigest()[:16]
    with pytest.raises(Exception, match="conditions.mode\\[0\\]: expected one of switch, binocular"):
        parse_study({**base, "conditions": {"object": ["C"], "mode": ["mirror"]}}, "s.yaml")
