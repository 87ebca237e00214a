"""Generator of the bundled demo tracking log (``config/demo_tracklog.jsonl``).

    python -m tracking.demo [--out config/demo_tracklog.jsonl] [--seconds 30] [--rate 120] [--seed 7]

The motion model (CAVE frame, the metallic object of the default scene centred at (0, 1.3, -0.2)):

* **Head** (120 Hz): the user walks slowly on an ellipse (0.25 m x 0.2 m, 20 s period) with a
  small gait bob, looks at the object, and looks around slowly (0.4 rad yaw, 7 s period:
  at most 0.36 rad/s). Five *fast head turns* (1.2 rad in 0.25 s, peak 7.2 rad/s, held 0.6 s,
  then back) take omega above 2 pi rad/s; one *slow turn* (1.4 rad over 1.2 s, peak 1.75 rad/s)
  stays below it.
* **Wand** (120 Hz): held at the right hip; from 10 s it reaches to the object, presses button 0
  at 12 s with its tip 0.21 m from the object's centre (inside the 0.3 m grab radius), moves it
  on a 0.15 m circle while rolling it by up to 90 deg, releases at 18 s and returns by 20 s.
* **Noise**: the FASTRAK's specified static accuracy, 0.08 cm RMS in position and 0.15 deg RMS
  in orientation, as independent Gaussian noise per sample (seeded, reproducible).

:func:`truth` gives the noise-free poses, so benchmarks can measure filters against them.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from cave.geometry.poses import quat_from_axis_angle, quat_multiply, quat_normalize
from cave.geometry.samples import TrackerSample
from cave.wire.tracklog import TrackLogWriter

OBJECT = np.array([0.0, 1.3, -0.2])
FAST_TURNS = (5.0, 8.5, 15.0, 22.5, 26.5)  # start times, s
FAST_AMPLITUDE, FAST_RAMP, HOLD = 1.4, 0.22, 0.6
SLOW_TURN, SLOW_RAMP = 24.0, 1.2  # a turn that stays below 2 pi rad/s
SHAKE_START, SHAKE_LENGTH, SHAKE_AMPLITUDE, SHAKE_HZ = 19.0, 1.6, 0.6, 2.5
GRAB, RELEASE = 12.0, 18.0
POSITION_NOISE_M = 0.0008  # FASTRAK: 0.08 cm RMS
ORIENTATION_NOISE_RAD = math.radians(0.15)  # FASTRAK: 0.15 deg RMS


def _smoothstep(x: float) -> float:
    x = min(1.0, max(0.0, x))
    return x * x * (3.0 - 2.0 * x)


def _turn(t: float, start: float, ramp: float, amplitude: float) -> float:
    """0 -> amplitude over ``ramp`` s, hold ``HOLD`` s, back over ``ramp`` s."""
    return amplitude * (_smoothstep((t - start) / ramp) - _smoothstep((t - start - ramp - HOLD) / ramp))


def _look(direction, extra_yaw: float) -> np.ndarray:
    """Head orientation whose -z axis points along ``direction``, then turned by ``extra_yaw``."""
    d = np.asarray(direction, float)
    yaw = math.atan2(-d[0], -d[2]) + extra_yaw
    pitch = math.atan2(d[1], math.hypot(d[0], d[2]))
    return quat_normalize(
        quat_multiply(quat_from_axis_angle([0, 1, 0], yaw), quat_from_axis_angle([1, 0, 0], pitch))
    )


def head_truth(t: float) -> tuple[np.ndarray, np.ndarray]:
    phase = 2 * math.pi * t / 20.0
    pos = np.array(
        [
            0.25 * math.sin(phase),
            1.65 + 0.015 * math.sin(2 * math.pi * t / 0.55),
            0.35 + 0.2 * math.cos(phase),
        ]
    )
    yaw = 0.4 * math.sin(2 * math.pi * t / 7.0)
    yaw += sum(
        _turn(t, s, FAST_RAMP, FAST_AMPLITUDE * (1 if k % 2 else -1)) for k, s in enumerate(FAST_TURNS)
    )
    yaw += _turn(t, SLOW_TURN, SLOW_RAMP, FAST_AMPLITUDE)
    if SHAKE_START <= t <= SHAKE_START + SHAKE_LENGTH:
        yaw += SHAKE_AMPLITUDE * math.sin(2 * math.pi * SHAKE_HZ * (t - SHAKE_START))
    return pos, _look(OBJECT - pos, yaw)


def wand_truth(t: float) -> tuple[np.ndarray, np.ndarray, int]:
    head, _ = head_truth(t)
    rest = head + np.array([0.22, -0.55, -0.25])
    hold = OBJECT + np.array([0.1, 0.0, 0.28])  # tip (0.1 m along -z) 0.21 m from the centre
    reach = _smoothstep((t - 10.0) / 2.0) - _smoothstep((t - RELEASE) / 2.0)
    pos = rest + reach * (hold - rest)
    roll = 0.0
    if GRAB + 0.5 <= t <= RELEASE - 0.5:
        u = (t - GRAB - 0.5) / (RELEASE - GRAB - 1.0)
        ramp = math.sin(math.pi * u)
        pos = pos + 0.15 * ramp * np.array([math.sin(2 * math.pi * u), 0.6 * math.sin(4 * math.pi * u), 0.0])
        roll = math.radians(90.0) * ramp
    quat = quat_normalize(
        quat_multiply(quat_from_axis_angle([0, 1, 0], 0.15), quat_from_axis_angle([0, 0, 1], roll))
    )
    buttons = 1 if GRAB <= t < RELEASE else 0
    return pos, quat, buttons


def truth(t: float) -> dict[str, TrackerSample]:
    """Noise-free head and wand samples at time ``t`` (s)."""
    hp, hq = head_truth(t)
    wp, wq, buttons = wand_truth(t)
    return {
        "head": TrackerSample(t, "head", tuple(hp.tolist()), tuple(hq.tolist())),
        "wand": TrackerSample(t, "wand", tuple(wp.tolist()), tuple(wq.tolist()), buttons, (0.0, 0.0)),
    }


def _noisy(s: TrackerSample, rng: np.random.Generator) -> TrackerSample:
    """The sample as a tracker reports it: noise added, then rounded (1 um, 1e-9 s, 1e-9)."""
    pos = np.asarray(s.pos) + rng.normal(0.0, POSITION_NOISE_M, 3)
    axis = rng.normal(size=3)
    angle = rng.normal(0.0, ORIENTATION_NOISE_RAD)
    quat = quat_normalize(quat_multiply(quat_from_axis_angle(axis, angle), s.quat))
    quat = quat_normalize(np.round(quat, 9))
    return TrackerSample(
        round(s.t, 9), s.sensor, tuple(np.round(pos, 6).tolist()), tuple(quat.tolist()), s.buttons, s.axes
    )


def generate(seconds: float = 30.0, rate: float = 120.0, seed: int = 7):
    """Noisy samples, head then wand at each tick, as the tracker would report them."""
    rng = np.random.default_rng(seed)
    for k in range(int(round(seconds * rate))):
        t = k / rate
        for s in truth(t).values():
            yield _noisy(s, rng)


def write(path: str | Path, seconds: float = 30.0, rate: float = 120.0, seed: int = 7) -> int:
    with TrackLogWriter(
        path, frame="cave", generator="tracking.demo", seconds=seconds, rate_hz=rate, seed=seed,
        noise={"position_m": POSITION_NOISE_M, "orientation_deg": 0.15},
    ) as w:  # fmt: skip
        for s in generate(seconds, rate, seed):
            w.write(s)
        return w.count


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Write the demo tracking log.")
    p.add_argument(
        "--out", default=str(Path(__file__).resolve().parent.parent / "config" / "demo_tracklog.jsonl")
    )
    p.add_argument("--seconds", type=float, default=30.0)
    p.add_argument("--rate", type=float, default=120.0)
    p.add_argument("--seed", type=int, default=7)
    a = p.parse_args(argv)
    n = write(a.out, a.seconds, a.rate, a.seed)
    print(f"wrote {n} samples to {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
