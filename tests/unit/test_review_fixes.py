"""Defects a review found after issues 9 and 10, each pinned by a test."""

from __future__ import annotations

import math

from cave.config import load_config
from cave.frame.compose import FrameComposer
from cave.geometry.samples import TrackerSample
from cave.wire.protocol import Ready
from master.barrier import Barrier
from tracking.filters import OneEuro
from tracking.sources import CalibratedSource
from tracking.vrpn import POS_QUAT, decode_pos_quat


def test_a_wall_that_says_bye_mid_frame_costs_no_timeout_and_rejoins_like_a_new_wall():
    b = Barrier(["a", "b"], timeout_s=0.2, readmit_frames=10, readmit_frames_max=640)
    b.join("a"), b.join("b")
    b.open(0, 0.0)
    b.ready(0, Ready("a", 0, 1.0), 0.01)
    b.leave("b")
    assert b.complete(0.02)  # not waited for any more
    r = b.close(0.02)
    assert r.late == [] and b.drops == {}
    b.join("b")  # a restarted wall that receives: live again at once, no probation
    assert "b" in b.live


def test_one_absurd_pose_does_not_poison_the_filter():
    f = OneEuro(1.0, 0.5, 1.0)
    f(TrackerSample(0.0, "head", (0.0, 1.6, 0.0)))
    f(TrackerSample(0.01, "head", (1e308, 1.6, 0.0)))
    out = [f(TrackerSample(0.02 + 0.01 * k, "head", (0.0, 1.6, 0.0))) for k in range(5)]
    assert all(math.isfinite(v) for s in out for v in s.pos)


def test_the_filter_keeps_buttons_of_a_sample_with_the_same_time_stamp():
    f = OneEuro(1.0, 0.5, 1.0)
    f(TrackerSample(1.0, "wand", (0.0, 1.0, 0.0), buttons=1))
    assert f(TrackerSample(1.0, "wand", (0.0, 1.0, 0.0), buttons=0)).buttons == 0  # the release is kept


class Fixed:
    finished, status, problems = False, "running", []

    def __init__(self, samples):
        self.samples = samples

    def read(self, timeout):
        out, self.samples = self.samples, []
        return out

    def restart_clock(self):
        pass

    def close(self):
        pass


def test_samples_that_overflow_in_the_stages_are_dropped_and_counted():
    from tracking.calibration import Calibration

    source = CalibratedSource(Fixed([TrackerSample(0.0, "head", (1e308, 0.0, 0.0)),
                                     TrackerSample(0.0, "head", (0.5, 0.0, 0.0))]),
                              Calibration(scale=10.0))  # fmt: skip
    (kept,) = source.read(0.0)
    assert kept.pos == (5.0, 0.0, 0.0) and source.dropped == 1


def test_vrpn_positions_beyond_a_kilometre_are_no_pose():
    ok = POS_QUAT.pack(0, 0, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0)
    far = POS_QUAT.pack(0, 0, 1e300, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0)
    assert decode_pos_quat(ok) is not None and decode_pos_quat(far) is None


def test_the_composer_keeps_only_the_sensors_a_frame_uses(default_config_path):
    fc = FrameComposer(load_config(default_config_path))
    for k in range(5000):
        fc.update(TrackerSample(k * 0.001, f"station{1000 + k}", (0.0, 1.0, 0.0)))
    fc.update(TrackerSample(6.0, "head", (0.0, 1.6, 0.0)))
    assert set(fc.latest) == {"head"}


def test_one_corrupt_device_stamp_does_not_shift_the_clock_map():
    from tracking.serial_driver import OUTLIERS_BEFORE_RESET, ClockMap

    m = ClockMap(window_s=10.0)
    for k in range(100):
        assert abs(m.map(k * 0.01, 1000.0 + k * 0.01) - (1000.0 + k * 0.01)) < 1e-9
    m.map(1e30, 1001.0)  # one corrupt stamp
    assert abs(m.map(1.01, 1001.01) - 1001.01) < 1e-9  # and the next ones keep the good offset
    for k in range(OUTLIERS_BEFORE_RESET):  # a real reset of the device clock: many in a row
        m.map(5000.0 + k, 1002.0 + k)
    assert abs(m.map(5000.0 + 30, 1002.0 + 30) - (1002.0 + 30)) < 1e-6


def test_wall_names_must_be_usable_as_file_and_process_names(tmp_path):
    import pytest
    import yaml

    from cave.config import ConfigError, default_config_path, parse_config

    d = yaml.safe_load(default_config_path().read_text())
    for bad in ("le/ft", "../x", "-front", "a b"):
        d["walls"][0]["name"] = bad
        with pytest.raises(ConfigError, match="is not a usable wall name"):
            parse_config(d, base=tmp_path)
    d["walls"][0]["name"] = "left_1.a-b"
    assert parse_config(d, base=tmp_path).walls[0].name == "left_1.a-b"


def test_overwrite_clears_only_a_folder_that_held_a_run(tmp_path):
    from tools.run import MARKER, claim_out

    home = tmp_path / "home"
    (home / "logs").mkdir(parents=True)
    (home / "logs" / "precious.txt").write_text("not a cave run")
    assert isinstance(claim_out(home, overwrite=True), str)  # refused: no marker
    assert (home / "logs" / "precious.txt").exists()
    run = tmp_path / "run"
    lock = claim_out(run, overwrite=False)
    assert not isinstance(lock, str) and (run / MARKER).exists()
    (run / "logs").mkdir()
    lock.close()
    again = claim_out(run, overwrite=True)
    assert not isinstance(again, str) and not (run / "logs").exists()
    again.close()


def test_a_log_header_whose_seconds_is_no_number_gives_no_estimate(tmp_path):
    from tools.launch import RunOptions
    from tools.run import expected_seconds

    log = tmp_path / "h.jsonl"
    log.write_text('{"format": "cave-tracklog", "version": 1, "units": "m", "frame": "cave", "seconds": null}\n')
    assert math.isnan(expected_seconds(RunOptions(out=tmp_path), str(log)))


def test_a_symlink_at_the_secret_key_is_refused_not_followed(tmp_path):
    import os

    import pytest

    from cluster.curve import SecurityError, generate

    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (tmp_path / "front.key_secret").symlink_to(victim)
    with pytest.raises(SecurityError, match="cannot write the secret key"):
        generate(tmp_path, "front")
    assert victim.read_text() == "precious"
    public, secret = generate(tmp_path, "left")
    assert os.stat(secret).st_mode & 0o777 == 0o600 and os.stat(public).st_mode & 0o777 == 0o644
