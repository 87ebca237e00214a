"""Defects a review found after issues 9 and 10, each pinned by a test."""

from __future__ import annotations

import math

from cave.compose import FrameComposer
from cave.config import load_config
from cave.protocol import Ready
from cave.samples import TrackerSample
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
