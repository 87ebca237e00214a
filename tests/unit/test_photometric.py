"""Photometric calibration (issue 25, item 4): transfer curves from photometer readings, and
``cave calibrate photometric`` writing each measured output's gamma."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from cave.config import load_config
from cave.projectors import WarpError
from cave.projectors.photometric import RAMP_LEVELS, fit_transfer
from tests.integration.helpers import ROOT
from tools.calibrate import main as calibrate_main


def readings(gamma: float, peak: float = 180.0, black: float = 0.3, noise: float = 0.0, seed: int = 0) -> list[float]:
    v = np.asarray(RAMP_LEVELS)
    lum = black + (peak - black) * v**gamma
    return (lum * (1.0 + noise * np.random.default_rng(seed).standard_normal(len(v)))).tolist()


@pytest.mark.parametrize("gamma", [2.2, 2.6])
def test_a_known_gamma_is_recovered_from_synthetic_readings(gamma):
    exact = fit_transfer(RAMP_LEVELS, readings(gamma))
    assert exact.gamma == pytest.approx(gamma, abs=1e-4)
    assert exact.peak == pytest.approx(180.0, rel=1e-4) and exact.black == pytest.approx(0.3, rel=1e-3)
    assert exact.contrast == pytest.approx(600.0, rel=2e-3) and exact.rms_relative < 1e-6
    worst = max(abs(fit_transfer(RAMP_LEVELS, readings(gamma, noise=0.01, seed=s)).gamma - gamma) for s in range(20))
    assert worst <= 0.02, worst  # 1 % photometer noise on every reading, 20 sets


@pytest.mark.parametrize("levels, values, message", [
    (RAMP_LEVELS[:3], readings(2.2)[:3], "at least 4 readings"),
    (RAMP_LEVELS, readings(2.2)[:15], "as many readings as levels"),
    (RAMP_LEVELS, [0.0] + readings(2.2)[1:], "readings must be positive"),
    (RAMP_LEVELS, readings(2.2)[::-1], "the readings fall"),
    (RAMP_LEVELS, [float("nan")] + readings(2.2)[1:], "not a finite number"),
    ([v * 255 for v in RAMP_LEVELS], readings(2.2), "levels are signals in [0, 1]"),
])  # fmt: skip
def test_readings_that_make_no_curve_are_one_line(levels, values, message):
    with pytest.raises(WarpError, match=message.replace("[", r"\[").replace("]", r"\]")) as err:
        fit_transfer(levels, values, "r.yaml: outputs.front")
    assert str(err.value).startswith("r.yaml: outputs.front: ") and "\n" not in str(err.value)


def test_calibrate_photometric_writes_each_measured_outputs_gamma(tmp_path, capsys):
    config = ROOT / "config" / "two_projectors.yaml"
    names = [o.name for o in load_config(config).wall("front").outputs]
    data = {"levels": "ramp", "outputs": {f"front/{names[0]}": readings(2.4), f"front/{names[1]}": readings(2.6, 150.0, 0.5),
                                           "left": readings(2.2)}}  # fmt: skip
    (tmp_path / "r.yaml").write_text(yaml.safe_dump(data))
    new = tmp_path / "new.yaml"
    assert calibrate_main(["photometric", "--readings", str(tmp_path / "r.yaml"), "--config", str(config),
                           "--write", str(new)]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert f"front/{names[1]}" in out and "2.600" in out and "left/main" in out
    cfg = load_config(new)
    assert [o.gamma for o in cfg.wall("front").outputs] == [2.4, 2.6]
    assert [(o.name, o.gamma) for o in cfg.wall("left").outputs] == [("main", 2.2)]
    assert cfg.wall("front").outputs[1].luminance == (150.0, 0.5)  # peak and black, cd/m²
    from cave.study.results import display_of

    shown = display_of(cfg)["walls"]
    assert shown["front"]["outputs"][names[1]] == {"gamma": 2.6, "peak_cd_m2": 150.0, "black_cd_m2": 0.5, "contrast": 300.0}
    assert shown["left"]["outputs"]["main"]["contrast"] == 600.0 and shown["right"]["outputs"] == {}
    assert shown["front"]["crosstalk"] == list(cfg.wall("front").crosstalk)
    assert cfg.wall("right").outputs == ()  # not measured: unchanged
    old = load_config(config)
    assert [o.region for o in cfg.wall("front").outputs] == [o.region for o in old.wall("front").outputs]
    for bad, message in (({"outputs": {"floor": readings(2.2)}}, "outputs.floor: no wall 'floor'"),
                         ({"outputs": {"front": readings(2.2)}}, "name one as front/OUTPUT"),
                         ({"outputs": {"left/side": readings(2.2)}}, "wall 'left' has no output 'side'"),
                         ({"outputs": {"left": readings(2.2)[:4]}}, "4 readings for 16 levels")):  # fmt: skip
        (tmp_path / "bad.yaml").write_text(yaml.safe_dump(bad))
        assert calibrate_main(["photometric", "--readings", str(tmp_path / "bad.yaml"), "--config", str(config)]) == 1
        assert message in capsys.readouterr().out


@pytest.mark.parametrize("measured", [2.2, 2.6])
def test_crosstalk_is_cancelled_in_the_projectors_own_light_once_its_gamma_is_measured(measured):
    """The wall compensates crosstalk on values made for gamma 2.2, and the output pass re-encodes
    them for the projector's own gamma (outputs[].gamma): so once the photometric calibration has
    measured that gamma, what each eye sees through leaky glasses, in the projector's real light,
    is the target black + gain * L. With the gamma left at 2.2 on a 2.6 projector a ghost stays."""
    from cave.projectors import present_colour
    from cave.projectors.crosstalk import compensate, levels

    a = c = 0.05
    rng = np.random.default_rng(4)
    left, right = rng.random((64, 3)), rng.random((64, 3))
    left[:8] = 1.0  # the highlight in one eye ...
    right[:8] = 0.0  # ... where the other eye's image is dark: the ghost that matters
    fit = fit_transfer(RAMP_LEVELS, readings(measured, noise=0.005, seed=1))
    lv = levels(a, c)

    def seen(configured_gamma: float) -> tuple[np.ndarray, np.ndarray]:
        dl, dr = compensate(left, right, a, c)  # the wall's pass, on values made for 2.2
        light_l = present_colour(dl, gamma=configured_gamma) ** measured  # the projector's own light
        light_r = present_colour(dr, gamma=configured_gamma) ** measured
        return light_l + c * light_r, light_r + a * light_l

    target_l, target_r = lv.black + lv.gain * left**2.2, lv.black + lv.gain * right**2.2
    pl, pr = seen(fit.gamma)
    assert np.abs(pl - target_l).max() < 0.01 and np.abs(pr - target_r).max() < 0.01
    if measured != 2.2:
        ghost_l, _ = seen(2.2)
        assert np.abs(ghost_l - target_l).max() > 0.03  # unmeasured: the compensation misses
