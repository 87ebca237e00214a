"""Decoded-but-extreme FRAMEs through a wall's compute: the fuzzer behind the test and the benchmark.

:func:`fuzz_frames` builds ``n`` FRAMEs from a fixed seed, each with extreme but finite values
(positions and eyes up to the largest float64, eyes on and behind the screens, model matrices
with zero, tiny, huge, mirrored, sheared or rank-deficient 3x3 blocks and far translations,
huge omegas and times), sends each through :func:`cave.wire.protocol.encode` and
:func:`cave.wire.protocol.decode` so that only what a wall can really receive is used, and runs it
through :meth:`wall_node.compute.WallComputer.compute` of every wall of the config. Numpy's
``RuntimeWarning`` (overflow, invalid value, division by zero) counts as a crash here.

Outcomes (the keys of the returned counter):

* ``fresh``: every eye of the wall got a new frustum;
* ``kept``: some eye was unusable and the wall kept its last good frustum;
* ``undecodable``: the decoder refused the bytes (a ``ProtocolError``; nothing reached compute);
* ``error:<Name>``: compute raised a documented error (a :class:`cave.errors.CaveError`);
* ``crash:<Name>``: anything else (a bug: the count the test requires to be 0).
"""

from __future__ import annotations

import logging
import sys
import warnings
from collections import Counter

import numpy as np

from cave.config import Config, default_config_path, load_config
from cave.errors import CaveError
from cave.wire.protocol import Frame, Message, ObjectState, ProtocolError, decode, encode

BIG = sys.float_info.max
MAGNITUDES = (0.0, 5e-324, 1e-300, 1e-9, 1e-3, 0.3, 1.0, 3.0, 1e3, 1e6, 1e9, 1e17, 1e150, 1e300, BIG)


def _value(rng: np.random.Generator) -> float:
    return float(rng.choice((-1.0, 1.0)) * rng.choice(MAGNITUDES) * rng.uniform(0.5, 1.0))


def _xyz(v: np.ndarray) -> tuple[float, float, float]:
    return float(v[0]), float(v[1]), float(v[2])


def _vec(rng: np.random.Generator, near: np.ndarray | None = None) -> tuple[float, float, float]:
    """A point: sane (near ``near``), extreme in some components, or on a screen plane."""
    kind = rng.integers(6)
    if kind == 0 or near is None:
        return _value(rng), _value(rng), _value(rng)
    if kind == 1:  # one extreme component
        v = near.copy()
        v[rng.integers(3)] = _value(rng)
        return _xyz(v)
    if kind == 2:  # on or near a wall plane of the bundled CAVE (|x| or |z| = 1.5)
        v = near.copy()
        v[rng.choice((0, 2))] = float(rng.choice((-1.5, 1.5))) + float(rng.choice((0.0, 1e-9, -1e-9, -0.1, 1e-3)))
        return _xyz(v)
    return _xyz(near + rng.normal(0.0, 0.3, 3))


def _unit_quat(rng: np.random.Generator) -> tuple[float, float, float, float]:
    if rng.random() < 0.3:
        q: np.ndarray = np.zeros(4)
        q[rng.integers(4)] = rng.choice((-1.0, 1.0))
    else:
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
    x, y, z, w = (float(c) * float(rng.choice((1.0, 1.0 + 9e-4, 1.0 - 9e-4))) for c in q)
    return x, y, z, w


def _block(rng: np.random.Generator) -> np.ndarray:
    """A 3x3 block: rotation times an extreme scale, mirrored, sheared, rank-deficient or random."""
    q = np.asarray(_unit_quat(rng))
    x, y, z, w = q / np.linalg.norm(q)
    r = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip
    kind = rng.integers(6)
    if kind == 0:
        return r * abs(_value(rng))
    if kind == 1:  # non-uniform, possibly mirrored or zero along an axis
        return r * np.array([_value(rng) for _ in range(3)])
    if kind == 2:  # rank 1 or 2
        m = r.copy()
        m[:, rng.integers(3)] = 0.0
        if rng.random() < 0.5:
            m[:, rng.integers(3)] = m[:, rng.integers(3)]
        return m * abs(_value(rng))
    if kind == 3:  # random entries of mixed magnitude
        return np.array([[_value(rng) for _ in range(3)] for _ in range(3)])
    if kind == 4:  # a tiny shear of a sane rotation
        return r + rng.normal(0.0, 1e-12, (3, 3)) * rng.choice((0.0, 1.0))
    return r * float(rng.uniform(0.05, 3.0))


def _model(rng: np.random.Generator, near: np.ndarray) -> tuple[float, ...]:
    m = np.eye(4)
    m[:3, :3] = _block(rng)
    m[:3, 3] = _vec(rng, near)
    return tuple(float(v) for v in m.ravel())


def random_frame(rng: np.random.Generator, n_objects: int) -> Frame:
    """One FRAME with extreme but finite values (it may still fail to decode: a non-unit quaternion)."""
    head = np.array([0.0, 1.65, 0.3])
    head_pos = _vec(rng, head)
    base = np.asarray(head_pos) if rng.random() < 0.5 and np.abs(head_pos).max() < 1e6 else head
    left = _vec(rng, base + [-0.032, -0.05, -0.05])
    right = left if rng.random() < 0.05 else _vec(rng, base + [0.032, -0.05, -0.05])
    objects = tuple(
        ObjectState(
            _model(rng, np.array([0.0, 1.2, -0.5])),
            str(rng.choice(("none", "left", "right"))),
            bool(rng.integers(2)),
            bool(rng.integers(2)),
            abs(_value(rng)),
        )
        for _ in range(n_objects)
    )
    return Frame(
        _value(rng), head_pos, _unit_quat(rng), left, right, _vec(rng, head), _unit_quat(rng),
        int(rng.integers(0, 1 << 32)), int(rng.integers(2)), bool(rng.integers(2)), objects,
    )  # fmt: skip


def fuzz_frames(n: int, seed: int = 0, config: Config | None = None, failures: list | None = None) -> Counter:
    """Counts by outcome (see the module docstring) of ``n`` extreme FRAMEs on every wall.

    ``failures``, when given, receives ``(frame, wall name, exception)`` for every crash.
    """
    from wall_node.compute import WallComputer, load_scene

    config = config or load_config(default_config_path())
    scene = load_scene(config)
    computers = [WallComputer(config, wall, scene) for wall in config.walls]
    rng = np.random.default_rng(seed)
    counts: Counter = Counter()
    for number in range(n):
        frame = random_frame(rng, len(scene))
        try:
            body = decode(encode(Message(frame, frame=number))).body
        except ProtocolError:
            counts["undecodable"] += 1
            continue
        assert isinstance(body, Frame)  # a FRAME decodes to a Frame
        frame = body
        for computer in computers:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("error", RuntimeWarning)
                    wf = computer.compute(number, frame)
                counts["kept" if wf.kept_frustum else "fresh"] += 1
            except CaveError as exc:
                counts[f"error:{type(exc).__name__}"] += 1
            except Exception as exc:  # noqa: BLE001 - counting bugs is the point
                counts[f"crash:{type(exc).__name__}"] += 1
                if failures is not None:
                    failures.append((frame, computer.wall.name, exc))
    return counts


def crashes(counts: Counter) -> int:
    """How many outcomes of :func:`fuzz_frames` were not documented."""
    return sum(v for k, v in counts.items() if k.startswith("crash:"))


def main(argv: list[str] | None = None) -> int:  # pragma: no cover - the benchmark's entry
    args = argv if argv is not None else sys.argv[1:]
    n = int(args[0]) if args else 10_000
    seed = int(args[1]) if len(args) > 1 else 0
    logging.disable(logging.WARNING)  # every wall logs its kept-frustum episodes: thousands here
    counts = fuzz_frames(n, seed)
    width = max(len(k) for k in counts)
    for key, value in sorted(counts.items()):
        print(f"{key:<{width}}  {value:>10}")
    print(f"{'crashes':<{width}}  {crashes(counts):>10}  (of {n} FRAMEs, {sum(counts.values())} outcomes)")
    return 1 if crashes(counts) else 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
