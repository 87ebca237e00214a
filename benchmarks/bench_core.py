"""Benchmark of the pure core (issue 2): highlight classification, sample-point error, angle error.

    python benchmarks/bench_core.py [--quick]

Prints three tables. Times are the median of several runs on this machine, measured side by
side in one process; meshes come from ../shared/data when present.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from cave.config import Light, Material
from cave.geometry.meshes import load_mesh, torus
from cave.model.highlight import classify, prepare
from cave.model.switching import angle_acos, line_of_sight_angle

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
METAL = Material(diffuse=(0.7, 0.7, 0.7), specular=(1.0, 1.0, 1.0), shininess=60.0)
LIGHTS = [Light((0.0, 2.8, 0.5))]
EYES = [np.array(e) for e in ((0.0, 1.6, 0.5), (0.4, 1.7, 0.2), (-0.5, 1.5, 0.8), (0.2, 1.1, 0.6))]


def placed(mesh, size=0.6, at=(0.0, 1.2, -0.5)):
    """Model matrix scaling the mesh's bounding sphere to ``size`` metres across at ``at``."""
    centre, radius = mesh.bounding_sphere
    s = size / (2 * radius)
    m = np.eye(4)
    m[:3, :3] *= s
    m[:3, 3] = np.asarray(at) - s * centre
    return m


def timed(fn, repeat=7):
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def meshes(quick):
    out = []
    for name in ("cow.obj", "stanford-bunny.obj"):
        if (DATA / name).is_file():
            out.append((name, load_mesh(str(DATA / name))))
    out.append(
        ("torus 1000x500 (generated)", torus(1.0, 0.4, 1000 if not quick else 300, 500 if not quick else 150))
    )
    return out


def table_classification(quick):
    print("\nTable 1. Highlight classification per eye (vertices+centroid, 1 light, 1 ring)")
    print(
        f"{'mesh':<28} {'faces':>9} {'culled ms':>10} {'Mfaces/s':>9} {'no-cull ms':>11} {'speed-up':>9} {'same':>5}"
    )
    for name, mesh in meshes(quick):
        prep = prepare(mesh).warm()  # built once per mesh, not per frame
        model = placed(mesh)
        t_cull, t_full, same = [], [], True
        for eye in EYES:
            t_cull.append(timed(lambda eye=eye: classify(prep, model, METAL, LIGHTS, eye)))
            t_full.append(timed(lambda eye=eye: classify(prep, model, METAL, LIGHTS, eye, cull=False), 3))
            a = classify(prep, model, METAL, LIGHTS, eye)
            b = classify(prep, model, METAL, LIGHTS, eye, cull=False)
            same &= a.digest() == b.digest()
        c, f = statistics.median(t_cull), statistics.median(t_full)
        nf = len(mesh.faces)
        print(
            f"{name:<28} {nf:>9} {c * 1e3:>10.2f} {nf / c / 1e6:>9.1f} {f * 1e3:>11.2f} {f / c:>8.1f}x {str(same):>5}"
        )


def table_samples(quick):
    print("\nTable 2. Error against run time of the sample points (cow; reference: vertices + 16x16 grid)")
    path = DATA / "cow.obj"
    mesh = load_mesh(str(path)) if path.is_file() else torus(1.0, 0.4, 96, 48)
    prep = prepare(mesh)
    model = placed(mesh)
    rng = np.random.default_rng(0)
    eyes = [rng.uniform([-1.0, 1.0, 0.0], [1.0, 2.0, 1.2]) for _ in range(6 if quick else 16)]
    reference = []
    for eye in eyes:
        dense = classify(prep, model, METAL, LIGHTS, eye, rings=0, samples="grid:16").highlighted
        verts = classify(prep, model, METAL, LIGHTS, eye, rings=0, samples="vertices").highlighted
        reference.append(dense | verts)
    n_ref = sum(int(r.sum()) for r in reference)
    print(
        f"{'samples':<20} {'per face':>9} {'ms/eye':>8} {'missed':>7} {'extra':>6} {'wrong %':>8}   (over {len(eyes)} eyes, {n_ref} reference faces)"
    )
    for mode, per_face in (
        ("centroid", "1"),
        ("vertices", "3 shared"),
        ("vertices+centroid", "3+1"),
        ("grid:2", "4"),
        ("grid:3", "9"),
        ("grid:4", "16"),
        ("grid:8", "64"),
    ):
        prep.sample_set(mode)
        ms = (
            statistics.median(
                timed(lambda e=e: classify(prep, model, METAL, LIGHTS, e, rings=0, samples=mode), 3)
                for e in eyes[:4]
            )
            * 1e3
        )
        missed = extra = 0
        for eye, ref in zip(eyes, reference):
            got = classify(prep, model, METAL, LIGHTS, eye, rings=0, samples=mode).highlighted
            missed += int((ref & ~got).sum())
            extra += int((got & ~ref).sum())
        print(
            f"{mode:<20} {per_face:>9} {ms:>8.2f} {missed:>7} {extra:>6} {100 * (missed + extra) / max(n_ref, 1):>7.1f}%"
        )


def _acos_angle(o, d):
    """The paper's formula (3) in the arithmetic of the inputs' dtype."""
    c = np.sum(o * d, axis=-1) / (np.linalg.norm(o, axis=-1) * np.linalg.norm(d, axis=-1))
    return np.arccos(np.clip(c, -1, 1))


def _atan2_angle(o, d):
    """Our formula in the arithmetic of the inputs' dtype."""
    return np.arctan2(np.linalg.norm(np.cross(o, d), axis=-1), np.sum(o * d, axis=-1))


def table_angle():
    print("\nTable 3. Line-of-sight angle: max absolute error (rad) of acos (paper) vs atan2 (ours)")
    print(
        "         (each formula evaluated in float32 or float64; reference: long double on the same inputs)"
    )
    print(f"{'theta (rad)':>12} {'acos f32':>10} {'atan2 f32':>10} {'acos f64':>10} {'atan2 f64':>10}")
    d = np.array([1.0, 0.0, 0.0])
    thetas = [(f"{t:g}", t) for t in (1e-8, 1e-6, 1e-4, 1e-2, 1.0, np.pi / 2)]
    thetas += [(f"pi-{e:g}", np.pi - e) for e in (1e-2, 1e-4, 1e-6, 1e-8)]
    for label, theta in thetas:
        row = [f"{label:>12}"]
        for dtype in (np.float32, np.float64):
            rng = np.random.default_rng(1)
            perp = np.cross(rng.normal(size=(200, 3)), d)
            perp /= np.linalg.norm(perp, axis=1, keepdims=True)
            o = (np.cos(theta) * d + np.sin(theta) * perp).astype(dtype)
            dd = np.ascontiguousarray(np.broadcast_to(d, o.shape)).astype(dtype)
            exact = _atan2_angle(o.astype(np.longdouble), dd.astype(np.longdouble))
            for fn in (_acos_angle, _atan2_angle):
                got = fn(o, dd).astype(np.longdouble)
                row.append(f"{float(np.max(np.abs(got - exact))):>10.2e}")
        print(" ".join(row))
    # cave.model.switching.line_of_sight_angle is the float64 atan2 column (checked here)
    o = np.array([np.cos(1e-8), np.sin(1e-8), 0.0])
    assert abs(line_of_sight_angle(o, d) - _atan2_angle(o, d)) == 0.0
    assert angle_acos(o, d) == _acos_angle(o, d)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller meshes, fewer eyes")
    args = parser.parse_args()
    table_classification(args.quick)
    table_samples(args.quick)
    table_angle()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
