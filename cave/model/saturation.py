"""The fast evaluator behind :mod:`cave.model.highlight`: which sample points saturate under Phong.

Shading (the same formula as the renderer's fragment shader), per light with position ``lp``
and intensity ``I``, at a point ``p`` with unit normal ``N`` and eye ``e``::

    L = (lp - p)/|lp - p|,  V = (e - p)/|e - p|,  R = 2 (N.L) N - L
    colour += I * (kd * max(N.L, 0) + ks * max(R.V, 0)^n * [N.L > 0])

plus ``ambient``; a point saturates when the unclamped colour reaches 1 in r, g and b. A light
or eye lying on the surface contributes nothing (no direction).

Speed: the sample points are sorted into Morton-order patches of :data:`PATCH_BLOCK` with
bounding spheres and normal cones; a patch is evaluated only if an upper bound on ``R.V``
(``R.V <= 1 - 2 cos^2(gamma/2) sin^2(psi)``, from AM-GM) can reach the least ``R.V`` at which
the material can saturate (:func:`_rv_threshold`). The result is identical to evaluating every
point (:func:`phong_colour` is the reference; both are tested against each other).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

_TINY = 1e-24  # squared length (m^2) below which a direction is undefined


def _unit_rows(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 1e-300)


def sorted_unique(values: np.ndarray) -> np.ndarray:
    """``np.unique(values)``: the values flattened, sorted, each once; without the import of
    ``numpy.ma`` that ``np.unique`` makes on its first call (20-50 ms of a wall's start-up)."""
    s = np.sort(np.asarray(values), axis=None)
    return s[np.concatenate(([True], s[1:] != s[:-1]))] if s.size else s


def barycentric_grid(k: int) -> np.ndarray:
    """Weights ``(k*k, 3)`` of the centroids of the k^2 sub-triangles of a regular subdivision."""
    if k < 1:
        raise ValueError(f"k must be at least 1, got {k}")
    out = []
    for i in range(k):
        for j in range(k - i):
            out.append(((i + 1 / 3) / k, (j + 1 / 3) / k))  # upward sub-triangle
            if j < k - i - 1:
                out.append(((i + 2 / 3) / k, (j + 2 / 3) / k))  # downward sub-triangle
    uv = np.array(out)
    return np.column_stack([1.0 - uv.sum(axis=1), uv[:, 0], uv[:, 1]])


@dataclass(frozen=True, eq=False)
class SamplePoints:
    """Sample positions and unit normals (object frame), sorted into spatial patches.

    The evaluation rows are sorted along a Morton curve and padded to whole patches of
    ``block`` rows, ``order`` mapping each sorted row back to its sample index. They are held
    as float32 (``stacked``: positions relative to ``origin``, the samples' bounding-box centre,
    then normals), and every evaluation reads its rows back as float64 (:meth:`rows`), so the
    float32 values *are* the samples: the float64 inputs move by at most ~6e-8 of the object's
    extent (positions) and ~1e-7 rad (normals), and a normal's length is 1 within 1e-7 (the
    culling bounds allow :data:`NORMAL_SLACK` for it). ``points`` and ``normals`` in the
    caller's order are read back from the same rows when asked for. Each patch has a bounding
    sphere (``centre`` relative to ``origin``, ``radius``) and a normal cone (``axis``, half-angle
    ``cone`` in rad) for the culling bound, both of the float64 rows. Sets of at most
    :data:`WHOLE_MAX_ROWS` rows also keep their float64 rows with ``n.p`` and ``p.p`` (``whole``),
    so an evaluation gathers them instead of converting and multiplying again: the same values.
    """

    count: int  # S, samples
    order: np.ndarray  # (S_pad,) sample index of each sorted row (int32 below 2**31 samples)
    stacked: np.ndarray  # (S_pad, 6) float32: points - origin | normals
    origin: np.ndarray  # (3,) float64
    block: int
    centre: np.ndarray  # (P, 3), relative to origin
    radius: np.ndarray  # (P,)
    axis: np.ndarray  # (P, 3)
    cone: np.ndarray  # (P,)
    whole: tuple[np.ndarray, ...] | None = None  # small sets: every row's (p, n, n.p, p.p), float64

    def rows(self, which: np.ndarray | slice = slice(None)) -> tuple[np.ndarray, np.ndarray]:
        """(points - origin, normals) of sorted rows, float64 ``(R, 3)`` each."""
        return self.stacked[which, :3].astype(np.float64), self.stacked[which, 3:].astype(np.float64)

    def evaluation_rows(self, which: np.ndarray | slice) -> tuple[np.ndarray, ...]:
        """(p, n, n.p, p.p) of sorted rows in float64, for one evaluation."""
        if self.whole is not None:
            if isinstance(which, slice) and which == slice(None):
                return self.whole
            return tuple(a[which] for a in self.whole)
        p, n = self.rows(which)
        return p, n, np.einsum("ij,ij->i", n, p), np.einsum("ij,ij->i", p, p)

    def _rows(self) -> np.ndarray:
        """The sorted row of each sample (the first of its copies)."""
        rows = np.empty(self.count, dtype=np.intp)
        rows[self.order[::-1]] = np.arange(len(self.order) - 1, -1, -1)
        return rows

    @property
    def points(self) -> np.ndarray:
        """Positions ``(S, 3)`` in the caller's order (a new array on each call)."""
        return self.rows(self._rows())[0] + self.origin

    @property
    def normals(self) -> np.ndarray:
        """Unit (or zero) normals ``(S, 3)`` in the caller's order (a new array on each call)."""
        return self.rows(self._rows())[1]


PATCH_BLOCK = 64
#: How far from 1 the length of a stored (float32) normal may be, allowed for by the culling bounds.
NORMAL_SLACK = 1e-6
#: Below this many samples the patch test costs more than it saves (see the benchmark).
CULL_MIN_SAMPLES = 20000
#: Sets up to this many rows keep their float64 evaluation rows (64 bytes a row: at most 8.4 MB);
#: a 24,576-sample ring then classifies in 0.56 ms instead of 0.86 ms (culled).
WHOLE_MAX_ROWS = 1 << 17


#: Rows per block when building a sample set (bounds the temporaries: a few MB a block).
ROW_BLOCK = 1 << 17


def _morton_order(points: np.ndarray) -> np.ndarray:
    lo, hi = points.min(axis=0), points.max(axis=0)
    span = np.maximum(hi - lo, 1e-300)

    def spread(x):
        x = (x | (x << np.uint64(16))) & np.uint64(0x030000FF)
        x = (x | (x << np.uint64(8))) & np.uint64(0x0300F00F)
        x = (x | (x << np.uint64(4))) & np.uint64(0x030C30C3)
        return (x | (x << np.uint64(2))) & np.uint64(0x09249249)

    code = np.empty(len(points), dtype=np.uint64)
    for s in range(0, len(points), ROW_BLOCK):
        q = ((points[s : s + ROW_BLOCK] - lo) / span * 1023.0).astype(np.uint64)
        code[s : s + ROW_BLOCK] = (
            spread(q[:, 0]) | (spread(q[:, 1]) << np.uint64(1)) | (spread(q[:, 2]) << np.uint64(2))
        )
    return np.argsort(code, kind="stable")


def _sample_points(points: np.ndarray, normals: np.ndarray, patches: bool = True) -> SamplePoints:
    points = np.asarray(points, dtype=np.float64)
    count = len(points)
    block = PATCH_BLOCK if patches else max(count, 1)
    order = _morton_order(points) if patches and count > 1 else np.arange(count)
    pad = (-count) % block
    index: type[np.signedinteger[Any]] = np.int32 if count < 2**31 else np.int64
    order = np.concatenate([order, np.repeat(order[-1:], pad)]).astype(index)
    origin = 0.5 * (points.min(axis=0) + points.max(axis=0)) if count else np.zeros(3)
    stacked = np.empty((len(order), 6), dtype=np.float32)
    normals = np.asarray(normals)  # float64 or float32: stored as float32 either way
    for s in range(0, len(order), ROW_BLOCK):
        rows = order[s : s + ROW_BLOCK]
        np.subtract(points[rows], origin, out=stacked[s : s + ROW_BLOCK, :3], casting="same_kind")
        stacked[s : s + ROW_BLOCK, 3:] = normals[rows]
    samples = SamplePoints(count, order, stacked, origin, block, *_patch_bounds(stacked, block))
    if len(order) <= WHOLE_MAX_ROWS:
        object.__setattr__(samples, "whole", samples.evaluation_rows(np.arange(len(order))))
    return samples


def _patch_bounds(stacked: np.ndarray, block: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(centre, radius, axis, cone) of each patch of ``block`` rows, from the rows as evaluated."""
    centre = np.empty((len(stacked) // block, 3))
    radius, axis, cone = np.empty(len(centre)), np.empty((len(centre), 3)), np.empty(len(centre))
    step = max(1, 65536 // block)  # patches per chunk: float64 rows only a chunk at a time
    for lo in range(0, len(centre), step):
        hi = min(lo + step, len(centre))
        data = stacked[lo * block : hi * block].astype(np.float64)
        tiles_p = data[:, :3].reshape(-1, block, 3)
        tiles_n = _unit_rows(data[:, 3:]).reshape(-1, block, 3)
        c = 0.5 * (tiles_p.min(axis=1) + tiles_p.max(axis=1))
        centre[lo:hi] = c
        radius[lo:hi] = np.linalg.norm(tiles_p - c[:, None], axis=2).max(axis=1) * (1 + 1e-9) + 1e-12
        mean = tiles_n.sum(axis=1)
        mean_len = np.linalg.norm(mean, axis=1)
        a = np.divide(mean, mean_len[:, None], out=np.zeros_like(mean), where=mean_len[:, None] > 1e-9)
        axis[lo:hi] = a
        cosines = np.einsum("pbc,pc->pb", tiles_n, a)
        nonzero = np.linalg.norm(tiles_n, axis=2) > 0.5
        cosines = np.where(nonzero, cosines, 1.0)
        k = np.arccos(np.clip(cosines.min(axis=1), -1.0, 1.0)) + 1e-9
        cone[lo:hi] = np.where(mean_len > 1e-9, k, np.pi)
    return centre, radius, axis, cone


def _light_arrays(lights) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(lights, tuple) and len(lights) == 2 and isinstance(lights[0], np.ndarray):
        pos, inten = lights
    else:
        pos = np.array([lt.position for lt in lights], dtype=np.float64).reshape(-1, 3)
        inten = np.array([lt.intensity for lt in lights], dtype=np.float64).reshape(-1, 3)
    return np.asarray(pos, np.float64).reshape(-1, 3), np.asarray(inten, np.float64).reshape(-1, 3)


def _material_arrays(material):
    kd = np.asarray(material.diffuse, dtype=np.float64)
    ks = np.asarray(material.specular, dtype=np.float64)
    ka = np.asarray(getattr(material, "ambient", (0.0, 0.0, 0.0)), dtype=np.float64)
    n = float(material.shininess)
    if not (np.isfinite(kd).all() and np.isfinite(ks).all() and np.isfinite(ka).all()):
        raise ValueError("material coefficients must be finite")
    if not np.isfinite(n) or n < 0:
        raise ValueError(f"shininess must be finite and >= 0, got {n}")
    return kd, ks, ka, n


def _rv_threshold(kd, ks, ka, n, intensities) -> float | None:
    """A lower bound on max R.V that a saturating point must reach; None = nothing saturates.

    In a channel c where even full diffuse cannot saturate (need_c > 0), the specular term
    ``ks_c * sum(I_c) * m^n`` must make up ``need_c``, so ``m >= (need_c / (ks_c sum I_c))^(1/n)``.
    Returns ``-inf`` when diffuse and ambient alone can saturate every channel.
    """
    total = intensities.sum(axis=0)
    need = 1.0 - ka - kd * total * (1.0 + NORMAL_SLACK)  # N.L may exceed |L| by the normal's length
    threshold = -np.inf
    for c in range(3):
        if need[c] <= 0:
            continue
        supply = ks[c] * total[c]
        if supply <= 0 or need[c] > supply:
            return None
        if n > 0:
            threshold = max(threshold, (need[c] / supply) ** (1.0 / n) * (1.0 - 1e-9))
        else:
            threshold = max(threshold, 0.0)
    return threshold


def _patch_candidates(
    samples: SamplePoints, eye: np.ndarray, lpos: np.ndarray, threshold: float
) -> np.ndarray:
    """Patches where some point may reach ``R.V >= threshold`` for some light (conservative).

    For unit L, V and N with gamma = angle(L, V) and psi = angle(N, H), H = (L + V)/|L + V|:
    ``R.V = 2 (N.L)(N.V) - L.V <= 1 - 2 cos^2(gamma/2) sin^2(psi)`` (AM-GM on the product).
    Over a patch, L and V stay within asin(radius/distance) of their directions to the centre,
    which bounds gamma from above and psi from below through the normal cone.
    """
    c, rho = samples.centre, samples.radius
    v = eye - c
    dv = np.linalg.norm(v, axis=1)
    ok = np.zeros(len(c), dtype=bool)
    for lp in lpos:
        lv = lp - c
        dl = np.linalg.norm(lv, axis=1)
        inside = (dl <= rho) | (dv <= rho)
        dl_s, dv_s = np.maximum(dl, rho), np.maximum(dv, rho)
        spread_l = np.arcsin(np.minimum(rho / dl_s, 1.0))
        spread_v = np.arcsin(np.minimum(rho / dv_s, 1.0))
        lc, vc = lv / dl_s[:, None], v / dv_s[:, None]
        gamma = np.arccos(np.clip(np.einsum("ij,ij->i", lc, vc), -1.0, 1.0))
        gamma_max = np.minimum(np.pi, gamma + spread_l + spread_v)
        h = lc + vc
        h_len = np.linalg.norm(h, axis=1)
        eps = 2.0 * np.sin(0.5 * spread_l) + 2.0 * np.sin(0.5 * spread_v)
        spread_h = np.where(eps < h_len, np.arcsin(np.minimum(eps / np.maximum(h_len, 1e-300), 1.0)), np.pi)
        hc = h / np.maximum(h_len, 1e-300)[:, None]
        angle = np.arccos(np.clip(np.einsum("ij,ij->i", samples.axis, hc), -1.0, 1.0))
        psi_min = np.maximum(0.0, angle - samples.cone - spread_h)
        psi_max = np.minimum(np.pi, angle + samples.cone + spread_h)
        sin2 = np.minimum(np.sin(psi_min) ** 2, np.sin(psi_max) ** 2)
        bound = 1.0 - 2.0 * np.cos(0.5 * gamma_max) ** 2 * sin2
        ok |= inside | (h_len < 1e-9) | (bound >= threshold - 4 * NORMAL_SLACK)  # R.V grows as |N|^2
    return ok


def saturated_indices(samples: SamplePoints, eye, material, lights, cull: bool = True) -> np.ndarray:
    """Sorted sample indices whose unclamped Phong colour reaches 1 in r, g and b.

    ``eye`` and the light positions must be in the samples' frame. ``cull=False`` evaluates
    every point (the reference the culling is tested against).
    """
    kd, ks, ka, n = _material_arrays(material)
    lpos, lint = _light_arrays(lights)
    count = samples.count
    if (ka >= 1.0).all():
        return np.arange(count)
    threshold = _rv_threshold(kd, ks, ka, n, lint)
    if threshold is None or len(lpos) == 0:
        return np.zeros(0, dtype=np.int64)
    eye = np.asarray(eye, dtype=np.float64).reshape(3)
    if not np.isfinite(eye).all() or not np.isfinite(lpos).all() or not np.isfinite(lint).all():
        raise ValueError("eye and light positions must be finite")
    eye, lpos = eye - samples.origin, lpos - samples.origin  # the rows' frame
    if cull and threshold > 0 and len(samples.order) >= CULL_MIN_SAMPLES:
        keep = _patch_candidates(samples, eye, lpos, threshold)
        rows: np.ndarray | slice = np.flatnonzero(np.repeat(keep, samples.block))
        ids = samples.order[rows]
    else:
        rows, ids = slice(None), samples.order
    if len(ids) == 0:
        return ids.astype(np.int64)
    p, nrm, npp, pp = samples.evaluation_rows(rows)
    # Two products give p.e, p.lp and n.e, n.lp for every point and light.
    targets = np.vstack([eye, lpos]).T  # (3, 1 + L)
    p_dots, n_dots = p @ targets, nrm @ targets
    ndv = n_dots[:, 0] - npp
    vv = np.maximum(eye @ eye - 2.0 * p_dots[:, 0] + pp, 0.0)
    per_light = []
    candidate = np.zeros(len(ids), dtype=bool) if threshold > -np.inf else np.ones(len(ids), dtype=bool)
    for j, lp in enumerate(lpos):
        pl = p_dots[:, 1 + j]
        ndl = n_dots[:, 1 + j] - npp
        ll = np.maximum(lp @ lp - 2.0 * pl + pp, 0.0)
        ldv = lp @ eye - p_dots[:, 0] - pl + pp
        x = 2.0 * ndl * ndv - ldv  # (R.V) * |l| * |v| for a unit normal
        lit = (ndl > 0.0) & (ll > _TINY)
        per_light.append((ndl, ll, x, lit))
        if threshold > -np.inf:
            if threshold > 0:
                candidate |= lit & (x > 0.0) & (x * x >= threshold * threshold * ll * vv)
            else:
                candidate |= lit
    idx = np.flatnonzero(candidate)
    if len(idx) == 0:
        return idx.astype(np.int64)
    vlen = np.sqrt(vv[idx])
    colour = np.broadcast_to(ka, (len(idx), 3)).copy()
    for (ndl, ll, x, lit), intensity in zip(per_light, lint):
        llen = np.sqrt(ll[idx])
        on = lit[idx]
        cos_d = np.divide(ndl[idx], llen, out=np.zeros(len(idx)), where=on)
        rv = np.divide(x[idx], llen * vlen, out=np.zeros(len(idx)), where=on & (vlen > 1e-12))
        spec = np.where(on, np.power(np.clip(rv, 0.0, 1.0), n), 0.0)
        colour += intensity * (kd * cos_d[:, None] + ks * spec[:, None])
    return sorted_unique(ids[idx[(colour >= 1.0).all(axis=1)]]).astype(np.int64)


def saturated_points(samples: SamplePoints, eye, material, lights, cull: bool = True) -> np.ndarray:
    """Boolean mask over the samples (in their own order) of :func:`saturated_indices`."""
    mask = np.zeros(samples.count, dtype=bool)
    mask[saturated_indices(samples, eye, material, lights, cull)] = True
    return mask


def phong_colour(points, normals, eye, material, lights) -> np.ndarray:
    """Unclamped Phong colour ``(N, 3)`` at points with unit normals (reference formula)."""
    kd, ks, ka, n = _material_arrays(material)
    lpos, lint = _light_arrays(lights)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    v = _unit_rows(np.asarray(eye, dtype=np.float64) - points)
    colour = np.broadcast_to(ka, points.shape).copy()
    for lp, intensity in zip(lpos, lint):
        raw = lp - points
        lit_dir = _unit_rows(raw)
        ndl = np.einsum("ij,ij->i", normals, lit_dir)
        r = 2.0 * ndl[:, None] * normals - lit_dir
        rv = np.clip(np.einsum("ij,ij->i", r, v), 0.0, 1.0)
        on = ndl > 0
        spec = np.where(on, np.power(rv, n), 0.0)
        colour += intensity * (kd * np.maximum(ndl, 0.0)[:, None] + ks * spec[:, None])
    return colour
