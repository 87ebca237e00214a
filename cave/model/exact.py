"""The exact classifier (``highlight.sample_points: exact``): a face is highlighted when *any*
point of the triangle saturates, with the normal the display interpolates.

The display shades every fragment at barycentric ``b`` of a face with vertices ``p_i`` and
vertex normals ``n_i`` at ``p(b) = sum b_i p_i`` and ``N(b) = normalize(sum b_i n_i)``; a
point saturates when the unclamped Phong colour (:mod:`cave.model.saturation`) reaches 1 in r,
g and b. Writing ``f(b) = min_c colour_c(b) - 1``, a face is saturated when ``max_b f >= 0``.
This module decides that *bound before you sample*:

1. **Chunks.** Faces are sorted along a Morton curve of their centroids into chunks of
   :data:`CHUNK` faces, each with a bounding sphere (of all its vertices) and a normal cone (of
   all its vertex normals), and the chunks into groups of :data:`GROUP` (a sphere and a cone
   holding theirs). A group, then a chunk, whose upper bound of ``f`` (below) is negative is
   skipped.
2. **Faces.** In the surviving chunks each face gets the same bound from its own sphere and
   cone, then a tighter one from its spherical triangle of normals (below); faces that cannot
   reach 0 are dropped. The rest are sampled at their vertices, their centroid and, per light,
   the points where the blended normal points along the half vector and along the light (from
   the centroid; Cramer's rule on the three normals): a sample with ``f >= 0`` proves the face
   saturated.
3. **Branch and bound.** Each undecided face is split into 4 sub-triangles (edge midpoints),
   recursively; each sub-triangle is bounded and sampled at its centroid. A sub-triangle whose
   bound is negative is dropped; a face is saturated once a sample reaches 0, or once a
   sub-triangle's bound is within :data:`TIE` of its own sample while the bound is >= 0 (the
   true maximum there is then within ``TIE`` of saturating: a float32 tie, counted saturated);
   it is not saturated once no sub-triangle is left. A face still undecided after
   :data:`MAX_DEPTH` levels (only where a light or the eye lies on the face itself, where the
   directions have no limit), or with more than :data:`FACE_NODES` live sub-triangles (only
   where its vertex normals cancel along a line), is counted saturated: it never misses.

**The bound** of ``f`` over a region (a chunk, a face, a sub-triangle) with bounding sphere
(centre ``c``, radius ``rho``) and normal cone (unit axis ``a``, half-angle ``alpha``),
derived per light (position ``l``) and eye ``e``:

* *Normals.* ``N(b)`` is a positive combination of the region's vertex normals (of a
  sub-triangle: ``m_k = sum_i B_ki n_i`` at its barycentric corners ``B_k``, which span the same
  interpolated normals), so it lies in their convex cone, and so in any circular cone of
  half-angle < pi/2 containing them (such a cone is convex). ``a`` is the normalised sum of the
  unit vertex normals, ``alpha`` the largest angle from ``a`` to one of them; ``alpha >= pi/2``
  (or no usable axis) is replaced by pi: every direction.
* *Directions.* For every point ``p`` of the sphere the light direction ``L = (l - p)/|l - p|``
  is within ``sigma_L = asin(rho/|l - c|)`` of ``L_c = (l - c)/|l - c|`` (pi when the light is
  inside the sphere); the same for ``V`` with ``sigma_V``.
* *Diffuse.* ``angle(N, L) >= angle(a, L_c) - alpha - sigma_L =: t`` (triangle inequality on
  the sphere), so ``N.L <= cos(max(t, 0))``; if ``t >= pi/2``, ``N.L <= 0``: the light adds
  nothing (neither diffuse nor, through ``[N.L > 0]``, specular).
* *Specular, by reflection.* ``R = (2 N N^T - I) L``. For unit ``N, N'`` at angle ``delta``,
  ``|2NN^T - 2N'N'^T| = 2 sin(delta)`` (operator norm of two line projectors), so
  ``angle(R(N, L), R(N', L)) <= 2 delta`` (delta <= pi/2), and reflection is an isometry in
  ``L``. Hence ``angle(R, R_c) <= 2 alpha + sigma_L`` with ``R_c`` the reflection of ``L_c``
  about ``a``, and ``angle(R, V) >= angle(R_c, V_c) - 2 alpha - sigma_L - sigma_V =: u``:
  ``R.V <= cos(max(u, 0))``. This bound tends to the value at a point as the region shrinks,
  which is what lets the branch and bound converge.
* *Specular, by the half vector* (tighter on large regions; the culling bound of
  :mod:`cave.model.saturation`): with ``gamma = angle(L, V)`` and ``psi = angle(N, H)``,
  ``H = (L + V)/|L + V|``, ``R.V = 1 - 2 cos^2(gamma/2) sin^2(psi) - 2 sin^2(gamma/2) (N.T)^2
  <= 1 - 2 cos^2(gamma/2) sin^2(psi)`` (``T`` the unit vector of ``L - V``); over the region
  ``gamma <= angle(L_c, V_c) + sigma_L + sigma_V`` and ``psi`` lies in ``angle(a, H_c) +- (alpha +
  asin(eps/|L_c + V_c|))``, ``eps = 2 sin(sigma_L/2) + 2 sin(sigma_V/2)``, where ``sin^2`` is
  smallest at an end. The smaller of the two specular bounds is used, clipped to [0, 1],
  raised to ``n`` (``0^0 = 1`` as the shader: with ``n = 0`` a lit point has specular 1).
* *The spherical triangle* (faces; sub-triangles with :data:`TRIANGLES`): the angle from ``L_c``
  (or ``H_c``) to any ``N`` of the region is at least its exact angle to the convex cone of the
  three corner normals (:class:`_Triangle`: 0 inside, where the coefficients of Cramer's rule
  are all >= 0; else the angle to the nearest edge arc or corner), less ``sigma_L`` (or
  ``sigma_H``); the larger of this and the cone's lower bound is used.

Then ``colour_c <= ka_c + sum_lights I_c (kd_c max(N.L)^+ + ks_c max(R.V)^n)`` per channel and
``f <= min_c(that) - 1``. Every angle is computed as ``atan2(|u x v|, u.v)`` (accurate near 0
and pi) and every cone and spread is widened by :data:`ANGLE_SLACK`, so rounding only loosens
the bound. Degenerate cases: a zero-area face has a zero-radius sphere (its points are one
segment or point); a zero vertex normal adds nothing to the blend (the cone of the others); a
face whose three normals are all zero has no normal anywhere (colour = ambient, as the
reference's zero normal); a light or the eye on a point of the region gives a spread of pi.

Exactness is against the float64 formula of :func:`cave.model.saturation.phong_colour` on the
mesh's float64 positions and stored float32 vertex normals; the display computes in float32,
which moves the colour by ~1e-6 (the issue's allowance for ties is 1e-4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cave.model.saturation import _light_arrays, _material_arrays, _morton_order

#: Faces per chunk of the first bound.
CHUNK = 8
#: Chunks per group (the bound before the chunks' own).
GROUP = 16
#: A sub-triangle whose bound is within this of its own sample (bound >= 0) counts as saturated.
TIE = 1e-4
#: Levels of SPLIT-way splitting (a size of 2^-24) before an undecided face is counted saturated (never reached but
#: where a light or the eye lies on the face).
MAX_DEPTH = 24
#: Sub-triangles one face may keep at a level; a face with more (only where its vertex normals
#: cancel along a line, so the normal flips there and no cone bounds it) is counted saturated.
FACE_NODES = 4096
#: Radians added to every cone and spread (rounding of the angles: ~1e-15).
ANGLE_SLACK = 1e-9
#: Radians added to a face's stored (float32) cone: the rounding of its axis (~1e-7 rad).
FACE_SLACK = 1e-6
#: Sub-triangles per split (each level divides a triangle's size by this).
SPLIT = 2
#: Bound sub-triangles by their spherical triangles of normals too (not only their cones).
TRIANGLES = False
#: Squared length below which a direction is undefined (as :mod:`cave.model.saturation`).
_TINY = 1e-24
#: Faces per block when building the chunks / bounding faces (bounds the temporaries).
_BLOCK = 1 << 16


@dataclass(frozen=True, eq=False)
class FaceChunks:
    """Per-mesh data of the exact classifier: faces in Morton chunks with their bounds.

    ``order`` lists face ids chunk by chunk (chunk k is ``order[k*CHUNK:(k+1)*CHUNK]``, the last
    one shorter); ``centre``/``radius``/``axis``/``cone`` bound each chunk (object frame).
    ``vertices`` (float64) and ``normals`` (the stored float32 vertex normals) are the arrays
    the classification reads; ``faces`` the mesh's index array.
    """

    vertices: np.ndarray
    normals: np.ndarray
    faces: np.ndarray
    order: np.ndarray
    centre: np.ndarray
    radius: np.ndarray
    axis: np.ndarray
    cone: np.ndarray
    dead: np.ndarray  # (F,) bool: all three vertex normals zero (no normal anywhere)
    groups: tuple[np.ndarray, ...]  # (centre, radius, axis, cone) of each GROUP consecutive chunks
    face_centre: np.ndarray  # (F, 3) float32, each face's bounding sphere and normal cone
    face_radius: np.ndarray  # (F,) float32
    face_axis: np.ndarray  # (F, 3) float32
    face_cone: np.ndarray  # (F,) float32
    rank: np.ndarray  # (F,) each face's row in ``order``


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1] + u[..., 2] * v[..., 2]


def _norm(v: np.ndarray) -> np.ndarray:
    return np.sqrt(_dot(v, v))


def _cross3(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Row-wise cross products over the last axis."""
    out = np.empty(np.broadcast_shapes(u.shape, v.shape))
    out[..., 0] = u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1]
    out[..., 1] = u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2]
    out[..., 2] = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    return out


def _cross_norm(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return _norm(_cross3(u, v))


def _angle(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Angle between rows (any lengths > 0), accurate near 0 and pi."""
    return np.arctan2(_cross_norm(u, v), _dot(u, v))


def _cone(dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(axis, half-angle) of a circular cone containing the convex cone of ``dirs`` ``(R, K, 3)``
    (raw vectors; zero ones ignored); half-angle pi where no cone below pi/2 is found."""
    length = _norm(dirs)
    unit = np.divide(dirs, length[..., None], out=np.zeros_like(dirs), where=length[..., None] > 1e-300)
    s = unit.sum(axis=1)
    s_len = _norm(s)
    axis = np.divide(s, s_len[:, None], out=np.zeros_like(s), where=s_len[:, None] > 1e-12)
    ang = _angle(unit, axis[:, None, :])
    ang = np.where(length > 1e-300, ang, 0.0).max(axis=1) + ANGLE_SLACK
    half = np.where((s_len > 1e-12) & (ang < 0.5 * np.pi), ang, np.pi)
    return axis, half


def _sphere(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(centre, radius) of a ball containing the points ``(R, K, 3)`` (and so their hull)."""
    c = 0.5 * (points.min(axis=1) + points.max(axis=1))
    r = _norm(points - c[:, None, :]).max(axis=1)
    return c, r * (1 + 1e-9) + 1e-12 * (1.0 + _norm(c))


def _max3(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    return np.maximum(np.maximum(a, b), c)


class _Triangle:
    """The spherical triangle of a region's corner normals (unit ``u`` ``(R, 3, 3)``, zero rows
    where a corner normal is zero), for :meth:`distance`: a lower bound of the angle from a
    direction to their convex cone (the set the interpolated normal lies in)."""

    def __init__(self, u: np.ndarray, nonzero: np.ndarray):
        self.a, self.b = u, u[:, [1, 2, 0]]  # edge k: corner k to corner k + 1
        cr = _cross3(self.a, self.b)
        wl = _norm(cr)
        self.w = np.divide(cr, wl[..., None], out=np.zeros_like(cr), where=wl[..., None] > 1e-300)
        self.proper = wl > 1e-9
        self.det = _dot(u[:, 0], cr[:, 1])  # u0 . (u1 x u2)
        self.dual = cr[:, [1, 2, 0]]  # row k: u_{k+1} x u_{k+2}
        self.ok = nonzero.all(axis=1) & (np.abs(self.det) > 1e-9)  # a proper (not flat) triangle

    def distance(self, d: np.ndarray) -> np.ndarray:
        """Lower bound of ``angle(d, N)`` over ``N`` in the cone (unit ``d`` ``(R, 3)``); 0 where unknown.

        ``d = sum c_k u_k`` with ``c_k = d.(u_{k+1} x u_{k+2}) / det``; inside the cone iff every
        ``c_k >= 0``. Outside, the nearest point of the (simplicial, so pointed and convex) cone
        lies on an edge: the angle to the great-circle arc ``u_a u_b`` is ``atan2(|d.w|, |q|)``
        (``w`` its unit pole, ``q`` the projection of ``d`` on its plane) where ``q`` falls
        between ``u_a`` and ``u_b``, else the angle to the nearer end.
        """
        dd = d[:, None, :]
        outside = ((np.sign(self.det)[:, None] * _dot(dd, self.dual)) < -1e-12).any(axis=1)
        dw = _dot(dd, self.w)
        q = dd - dw[..., None] * self.w
        between = self.proper & (_dot(_cross3(self.a, q), self.w) >= 0.0) & (_dot(_cross3(q, self.b), self.w) >= 0.0)
        arc = np.arctan2(np.abs(dw), _norm(q))
        to_a = _angle(dd, self.a)
        ends = np.minimum(to_a, to_a[:, [1, 2, 0]])
        best = np.where(between, np.minimum(arc, ends), ends).min(axis=1)
        return np.where(self.ok & outside, np.maximum(best - ANGLE_SLACK, 0.0), 0.0)


def _face_bounds(p: np.ndarray, m: np.ndarray, triangle: bool = False) -> tuple:
    """(centre, radius, axis, cone[, triangle]) of triangles with corners ``p`` and raw corner
    normals ``m`` ``(K, 3, 3)``: the ball about the centroid through the farthest corner (it
    holds the triangle, their convex hull), the cone of :func:`_cone` (written out for 3 rows)
    and, if asked, the :class:`_Triangle` of the normals."""
    p0, p1, p2 = p[:, 0], p[:, 1], p[:, 2]
    c = (p0 + p1 + p2) / 3.0
    r = _max3(_norm(p0 - c), _norm(p1 - c), _norm(p2 - c)) * (1 + 1e-9) + 1e-12 * (1.0 + _norm(c))
    ln = _norm(m)
    nonzero = ln > 1e-300
    u = np.divide(m, ln[..., None], out=np.zeros_like(m), where=nonzero[..., None])
    s = u[:, 0] + u[:, 1] + u[:, 2]
    s_len = _norm(s)
    axis = np.divide(s, s_len[:, None], out=np.zeros_like(s), where=s_len[:, None] > 1e-12)
    ang = np.where(nonzero, _angle(u, axis[:, None, :]), 0.0).max(axis=1) + ANGLE_SLACK
    cone = np.where((s_len > 1e-12) & (ang < 0.5 * np.pi), ang, np.pi)
    if triangle:
        return c, r, axis, cone, _Triangle(u, nonzero)
    return c, r, axis, cone


def build(vertices: np.ndarray, normals: np.ndarray, faces: np.ndarray) -> FaceChunks:
    """The chunks of a mesh (vertex normals as stored: float32 unit or zero rows).

    Per-face bounds are kept in float32, widened for the rounding: the centre moves by at most
    ``2^-23 |c|`` per coordinate (added to the radius, itself rounded up), the unit axis by at
    most ~1e-7 rad (``FACE_SLACK`` added to the cone).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    nf = len(f)
    fc, fr = np.empty((nf, 3), np.float32), np.empty(nf, np.float32)
    fa, fk = np.empty((nf, 3), np.float32), np.empty(nf, np.float32)
    for s in range(0, nf, _BLOCK):
        g = f[s : s + _BLOCK]
        c, r, a, k = _face_bounds(v[g], normals[g].astype(np.float64))
        fc[s : s + _BLOCK] = c
        moved = _norm(fc[s : s + _BLOCK].astype(np.float64) - c)
        fr[s : s + _BLOCK] = (r + moved) * (1 + 1e-6) + 1e-30
        fa[s : s + _BLOCK] = a
        fk[s : s + _BLOCK] = np.where(k < np.pi, k + FACE_SLACK, np.pi)  # pi rounds up: still every direction
    order: np.ndarray = (_morton_order(fc.astype(np.float64)) if nf > 1 else np.arange(nf)).astype(
        np.int32 if nf < 2**31 else np.int64)
    n_chunks = -(-nf // CHUNK)
    centre, radius = np.empty((n_chunks, 3)), np.empty(n_chunks)
    axis, cone = np.empty((n_chunks, 3)), np.empty(n_chunks)
    pad = np.concatenate([order, np.repeat(order[-1:], n_chunks * CHUNK - nf)]) if nf else order
    step = max(1, _BLOCK // CHUNK)
    for lo in range(0, n_chunks, step):
        hi = min(lo + step, n_chunks)
        ids = f[pad[lo * CHUNK : hi * CHUNK]]  # (K*CHUNK, 3)
        pts = v[ids].reshape(hi - lo, CHUNK * 3, 3)
        nrm = normals[ids].astype(np.float64).reshape(hi - lo, CHUNK * 3, 3)
        centre[lo:hi], radius[lo:hi] = _sphere(pts)
        axis[lo:hi], cone[lo:hi] = _cone(nrm)
    zero = (normals == 0).all(axis=1)
    dead = zero[f].all(axis=1) if nf else np.zeros(0, dtype=bool)
    return FaceChunks(v, normals, f, order, centre, radius, axis, cone, dead, _groups(centre, radius, axis, cone),
                      fc, fr, fa, fk, _rank(order))  # fmt: skip


def _rank(order: np.ndarray) -> np.ndarray:
    rank = np.empty(len(order), dtype=order.dtype)
    rank[order] = np.arange(len(order), dtype=order.dtype)
    return rank


def _groups(centre, radius, axis, cone) -> tuple[np.ndarray, ...]:
    """Bounds of runs of :data:`GROUP` chunks: a ball holding their balls (``|c_i - C| + r_i``)
    and a cone holding their cones (``angle(A, a_i) + alpha_i``; pi from pi/2 on)."""
    count = len(radius)
    n = -(-count // GROUP)
    pad = n * GROUP - count
    c = np.concatenate([centre, np.repeat(centre[-1:], pad, axis=0)]).reshape(n, GROUP, 3)
    r = np.concatenate([radius, np.repeat(radius[-1:], pad)]).reshape(n, GROUP)
    a = np.concatenate([axis, np.repeat(axis[-1:], pad, axis=0)]).reshape(n, GROUP, 3)
    k = np.concatenate([cone, np.repeat(cone[-1:], pad)]).reshape(n, GROUP)
    gc = 0.5 * (c.min(axis=1) + c.max(axis=1))
    gr = (_norm(c - gc[:, None, :]) + r).max(axis=1) * (1 + 1e-9) + 1e-12 * (1.0 + _norm(gc))
    s = a.sum(axis=1)
    s_len = _norm(s)
    ga = np.divide(s, s_len[:, None], out=np.zeros_like(s), where=s_len[:, None] > 1e-12)
    ang = (_angle(a, ga[:, None, :]) + k).max(axis=1) + ANGLE_SLACK
    gk = np.where((s_len > 1e-12) & (ang < 0.5 * np.pi) & (k < np.pi).all(axis=1), ang, np.pi)
    return gc, gr, ga, gk


def _spread(d: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """Half-angle of the directions from a ball (radius rho) to a point at distance d from its centre."""
    inside = d <= rho
    return np.where(inside, np.pi, np.arcsin(np.minimum(rho / np.where(inside, 1.0, d), 1.0))) + ANGLE_SLACK


def _unit(v: np.ndarray) -> np.ndarray:
    ln = _norm(v)
    return np.divide(v, ln[:, None], out=np.zeros_like(v), where=ln[:, None] > 1e-300)


def upper_margin(centre, rho, axis, cone, eye, lpos, lint, kd, ks, ka, n, *, tri: _Triangle | None = None) -> np.ndarray:
    """Upper bound of ``min_c colour_c - 1`` over each region (sphere, normal cone): see the module.

    ``tri`` (of the region's corner normals) tightens the normal's angles to ``L`` and ``H``
    with the exact angle to their spherical triangle (:class:`_Triangle`).
    """
    count = len(rho)
    total = np.empty((count, 3))
    total[:] = ka
    v = eye - centre
    dv = _norm(v)
    sig_v = _spread(dv, rho)
    specular = bool((ks > 0).any())
    for lp, intensity in zip(lpos, lint):
        lv = lp - centre
        dl = _norm(lv)
        sig_l = _spread(dl, rho)
        t = _angle(axis, lv) - cone - sig_l
        lc = lv / np.maximum(dl, 1e-300)[:, None]
        if tri is not None:
            t = np.maximum(t, tri.distance(lc) - sig_l)
        lit = t < 0.5 * np.pi
        diffuse = np.where(lit, np.cos(np.clip(t, 0.0, np.pi)), 0.0)
        total += diffuse[:, None] * (intensity * kd)
        if not specular:
            continue
        vc = v / np.maximum(dv, 1e-300)[:, None]
        r0 = 2.0 * _dot(axis, lc)[:, None] * axis - lc
        u = _angle(r0, vc) - 2.0 * cone - sig_l - sig_v
        rv = np.cos(np.clip(u, 0.0, np.pi))
        # half-vector bound (AM-GM), on the same spreads
        gamma = np.minimum(np.pi, _angle(lc, vc) + sig_l + sig_v)
        h = lc + vc
        h_len = _norm(h)
        eps = 2.0 * np.sin(0.5 * np.minimum(sig_l, np.pi)) + 2.0 * np.sin(0.5 * np.minimum(sig_v, np.pi))
        ok = eps < h_len
        sig_h = np.where(ok, np.arcsin(np.minimum(eps / np.maximum(h_len, 1e-300), 1.0)), np.pi)
        psi = np.where(h_len > 1e-12, _angle(axis, h), 0.0)
        psi_lo = np.maximum(0.0, psi - cone - sig_h)
        if tri is not None:
            psi_lo = np.maximum(psi_lo, np.where(h_len > 1e-12, tri.distance(_unit(h)), 0.0) - sig_h)
        psi_hi = np.minimum(np.pi, psi + cone + sig_h)
        sin2 = np.where(ok & (h_len > 1e-12), np.minimum(np.sin(psi_lo) ** 2, np.sin(psi_hi) ** 2), 0.0)
        rv = np.minimum(rv, 1.0 - 2.0 * np.cos(0.5 * gamma) ** 2 * sin2)
        rv = np.clip(rv, 0.0, 1.0)
        spec = np.where(lit, np.power(rv, n) if n > 0 else 1.0, 0.0)
        total += spec[:, None] * (intensity * ks)
    return np.minimum(np.minimum(total[:, 0], total[:, 1]), total[:, 2]) - 1.0


def _aim(m: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Barycentric ``(K, 3)`` where the blend of raw normals ``m`` ``(K, 3, 3)`` points along ``d``
    (Cramer's rule), clipped into the triangle; the centroid where the normals are flat."""
    cr = _cross3(m[:, [1, 2, 0]], m[:, [2, 0, 1]])  # row k: m_{k+1} x m_{k+2}
    det = _dot(m[:, 0], cr[:, 0])
    b = _dot(d[:, None, :], cr) * np.sign(det)[:, None]
    b = np.maximum(b, 0.0)
    total = b.sum(axis=1)
    good = (np.abs(det) > 1e-12) & (total > 1e-300)
    return np.where(good[:, None], b / np.where(good, total, 1.0)[:, None], 1.0 / 3.0)


def _region_margin(p: np.ndarray, m: np.ndarray, args: tuple, triangle: bool) -> np.ndarray:
    """:func:`upper_margin` of triangles with corners ``p`` and raw corner normals ``m``."""
    bounds = _face_bounds(p, m, triangle)
    return upper_margin(*bounds[:4], *args, tri=bounds[4] if triangle else None)


def margin(points, normals, eye, lpos, lint, kd, ks, ka, n) -> np.ndarray:
    """``min_c colour_c - 1`` at points ``(R, 3)`` with raw (interpolated) normals: the reference
    formula (normalised normal; a light or the eye at the point adds no direction)."""
    length = _norm(normals)
    nrm = np.divide(normals, length[:, None], out=np.zeros_like(normals), where=length[:, None] > 1e-300)
    v = eye - points
    vv = _dot(v, v)
    vlen = np.sqrt(vv)
    nv = _dot(nrm, v)
    colour = np.empty(points.shape)
    colour[:] = ka
    for lp, intensity in zip(lpos, lint):
        lv = lp - points
        ll = _dot(lv, lv)
        llen = np.sqrt(ll)
        on = ll > _TINY
        ndl = np.divide(_dot(nrm, lv), llen, out=np.zeros(len(ll)), where=on)
        lit = on & (ndl > 0.0)
        x = 2.0 * ndl * nv - np.divide(_dot(lv, v), llen, out=np.zeros(len(ll)), where=on)
        rv = np.divide(x, vlen, out=np.zeros(len(ll)), where=lit & (vlen > 1e-12))
        spec = np.where(lit, np.power(np.clip(rv, 0.0, 1.0), n), 0.0)
        colour += np.where(lit, ndl, 0.0)[:, None] * (intensity * kd) + spec[:, None] * (intensity * ks)
    return np.minimum(np.minimum(colour[:, 0], colour[:, 1]), colour[:, 2]) - 1.0


@dataclass(frozen=True, eq=False)
class Reuse:
    """One full classification, kept for the eyes that come near it (:func:`saturated_faces`).

    ``cert`` (float32, in chunk order, shrunk toward 0 by 1e-6 for its rounding) holds per face
    what decided it: the best sample's margin (> 0: saturated), the largest bound of the pieces
    it was dropped in (< 0: not saturated), or 0 (a tie, the depth limit: recomputed each time).
    """

    key: bytes  # material and lights
    eye: np.ndarray
    reach: float  # the eye's least distance to the object (its group spheres)
    cert: np.ndarray
    result: np.ndarray


#: Reuse a kept classification while at most this share of the faces must be recomputed.
REUSE_MAX = 0.05
#: Classifications kept per mesh (both eyes of a wall and a little more).
REUSE_KEPT = 4
#: Meshes above this many faces keep none: writing and scanning the certificates costs what the
#: reuse saves (the 1.3M-face icosphere: 5.4 ms a frame either way at 2 mm a frame).
REUSE_MAX_FACES = 200_000


def _motion_bound(ks: np.ndarray, lint: np.ndarray, n: float, delta: float, reach: float) -> float:
    """How far ``min_c colour_c - 1`` can move at any point when the eye moves by ``delta``.

    V turns by at most ``asin(delta/reach)``; R.V (R fixed: the eye is not in it) moves by at most
    that angle (|V - V'| <= the angle), ``max(x, 0)^n`` by ``n`` times as much for ``n >= 1``, by
    at most its ``n``-th power for ``0 < n < 1``, not at all for ``n = 0``; diffuse and ambient do
    not depend on the eye. So each channel moves by at most ``sum_lights ks_c I_c`` times that.
    """
    if delta == 0.0:
        return 0.0
    if delta >= reach:
        return np.inf
    turn = float(np.arcsin(delta / reach)) * (1 + 1e-9) + ANGLE_SLACK
    k = float((np.maximum(ks, 0.0) * lint).sum(axis=0).max())
    if n == 0:
        return 0.0
    return k * (n * turn if n >= 1 else turn**n)


@dataclass
class Stats:
    """What one classification did (for the benchmark and the tests)."""

    chunks: int = 0
    chunks_kept: int = 0
    faces_bounded: int = 0
    faces_sampled: int = 0
    proven_by_samples: int = 0
    refined: int = 0
    nodes: int = 0
    depth: int = 0
    at_limit: int = 0
    reused: int = 0  # faces whose answer a kept classification proved


def _lattice(k: int) -> tuple[np.ndarray, np.ndarray]:
    """The regular subdivision of a triangle into k^2: barycentric weights ``(points, 3)`` of its
    lattice points and the 3 lattice points of each sub-triangle ``(k*k, 3)``."""
    points = [(i, j) for i in range(k + 1) for j in range(k + 1 - i)]
    at = {q: n for n, q in enumerate(points)}
    tris = []
    for i in range(k):
        for j in range(k - i):
            tris.append((at[i, j], at[i + 1, j], at[i, j + 1]))
            if j < k - i - 1:
                tris.append((at[i + 1, j], at[i + 1, j + 1], at[i, j + 1]))
    uv = np.array(points, dtype=np.float64) / k
    return np.column_stack([1.0 - uv.sum(axis=1), uv]), np.array(tris)


def saturated_faces(
    chunks: FaceChunks,
    eye,
    material,
    lights,
    transform: tuple[np.ndarray, np.ndarray] | None = None,
    stats: Stats | None = None,
    reuse: list[Reuse] | None = None,
) -> np.ndarray:
    """Boolean ``(F,)``: faces with a point whose unclamped Phong colour reaches 1 in r, g and b.

    ``eye`` and the lights in the chunks' (object) frame; ``transform`` = (3x3 ``A``, ``t``)
    places the object by a non-similarity affine map instead (``eye``, lights in the world):
    points ``A p + t`` and normals ``A^-T n`` (unnormalised, as the vertex shader passes them),
    bounded per face without the chunks.

    ``reuse`` (a list the caller keeps per mesh, similarity frames only): the nearest kept
    classification with the same material and lights answers every face whose certificate is
    further from 0 than :func:`_motion_bound` for the eye's move; the others are classified
    again. Where more than :data:`REUSE_MAX` of the faces would be, the whole mesh is, and kept.
    """
    st = stats if stats is not None else Stats()
    kd, ks, ka, n = _material_arrays(material)
    lpos, lint = _light_arrays(lights)
    nf = len(chunks.faces)
    out = np.zeros(nf, dtype=bool)
    if nf == 0:
        return out
    if (ka >= 1.0).all():
        out[:] = True
        return out
    eye = np.asarray(eye, dtype=np.float64).reshape(3)
    if not np.isfinite(eye).all() or not np.isfinite(lpos).all() or not np.isfinite(lint).all():
        raise ValueError("eye and light positions must be finite")
    if len(lpos) == 0:
        return out
    args = (eye, lpos, lint, kd, ks, ka, n)
    # a channel that cannot reach 1 even with every light at full diffuse and specular
    best = ka + lint.sum(axis=0) * (np.maximum(kd, 0.0) + np.maximum(ks, 0.0))
    if (best < 1.0).any():
        return out
    cert: np.ndarray | None = None
    if reuse is not None and transform is None and nf <= REUSE_MAX_FACES:
        key = b"".join(np.ascontiguousarray(x, dtype=np.float64).tobytes() for x in (kd, ks, ka, [n], lpos, lint))
        kept = [r for r in reuse if r.key == key]
        if kept:
            near = min(kept, key=lambda r: float(np.linalg.norm(eye - r.eye)))
            move = _motion_bound(ks, lint, n, float(np.linalg.norm(eye - near.eye)), near.reach)
            if np.isfinite(move):
                unsure = np.flatnonzero(np.abs(near.cert) <= move)
                if len(unsure) <= REUSE_MAX * nf:
                    faces = chunks.order[unsure]
                    faces = faces[~chunks.dead[faces]]
                    out = near.result.copy()
                    out[faces] = False
                    st.reused = nf - len(faces)
                    for s in range(0, len(faces), _BLOCK):
                        out[_faces_block(chunks, faces[s : s + _BLOCK], None, args, st)] = True
                    return out
        cert = np.zeros(nf, dtype=np.float32)
    if transform is None:
        gc, gr, ga, gk = chunks.groups
        gub = upper_margin(gc, gr, ga, gk, *args)
        if cert is not None:
            cert[:] = np.repeat(_shrunk(gub), GROUP * CHUNK)[:nf]
        g = np.flatnonzero(gub >= 0.0)
        ids = (g[:, None] * GROUP + np.arange(GROUP)).ravel()
        ids = ids[ids < len(chunks.radius)]
        st.chunks = len(ids)
        cub = upper_margin(chunks.centre[ids], chunks.radius[ids], chunks.axis[ids], chunks.cone[ids], *args)
        if cert is not None:
            rows = (ids[:, None] * CHUNK + np.arange(CHUNK)).ravel()
            inside = rows < nf
            cert[rows[inside]] = np.repeat(_shrunk(cub), CHUNK)[inside]
        keep = ids[cub >= 0.0]
        st.chunks_kept = len(keep)
        starts = keep * CHUNK
        rows = (starts[:, None] + np.arange(CHUNK)).ravel()
        faces = chunks.order[rows[rows < nf]]
    else:
        faces = np.arange(nf)
    faces = faces[~chunks.dead[faces]]
    found: list[np.ndarray] = []
    for s in range(0, len(faces), _BLOCK):
        found.append(_faces_block(chunks, faces[s : s + _BLOCK], transform, args, st, cert))
    if found:
        out[np.concatenate(found)] = True
    if reuse is not None and cert is not None:
        reach = float(np.min(_norm(eye - chunks.groups[0]) - chunks.groups[1]))
        if reach > 0.0:
            reuse.append(Reuse(key, eye.copy(), reach, cert, out.copy()))
            del reuse[:-REUSE_KEPT]
    return out


def _shrunk(values: np.ndarray) -> np.ndarray:
    """float32 of certificates, moved toward 0 by more than their rounding."""
    return (np.asarray(values, dtype=np.float64) * (1.0 - 1e-6)).astype(np.float32)


def _faces_block(chunks: FaceChunks, faces: np.ndarray, transform, args, st: Stats,
                 cert: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
    """Saturated ones among ``faces`` (ids), by the per-face bound, samples and refinement
    (``cert``: each face's certificate written at its row, see :class:`Reuse`)."""

    def note(ids: np.ndarray, values) -> None:
        if cert is not None:
            cert[chunks.rank[ids]] = _shrunk(values)

    st.faces_bounded += len(faces)
    if transform is None:
        ub = upper_margin(chunks.face_centre[faces].astype(np.float64), chunks.face_radius[faces].astype(np.float64),
                          chunks.face_axis[faces].astype(np.float64), chunks.face_cone[faces].astype(np.float64),
                          *args)  # fmt: skip
        note(faces, ub)
        faces, ub = faces[ub >= 0.0], ub[ub >= 0.0]
        if len(faces) == 0:
            return faces
    idx = chunks.faces[faces]
    p = chunks.vertices[idx]  # (K, 3, 3)
    m = chunks.normals[idx].astype(np.float64)
    if transform is not None:
        a, t = transform
        p = p @ a.T + t
        m = m @ np.linalg.inv(a)  # rows: (A^-T n)^T = n^T A^-1
        ub = upper_margin(*_face_bounds(p, m), *args)
        live = ub >= 0.0
        faces, p, m, ub = faces[live], p[live], m[live], ub[live]
        if len(faces) == 0:
            return faces
    # the faces' own spherical triangles of normals (tighter than their cones)
    tight = _region_margin(p, m, args, True)
    ub = np.minimum(ub, tight)
    note(faces, ub)
    live = ub >= 0.0
    faces, p, m, ub = faces[live], p[live], m[live], ub[live]
    if len(faces) == 0:
        return faces
    st.faces_sampled += len(faces)
    # lower test: the vertices, the centroid and, per light, the points whose normal points
    # along the half vector and along the light (their estimates from the centroid)
    w: list[np.ndarray] = [np.eye(3), np.full((1, 3), 1.0 / 3.0)]
    centroid = p.mean(axis=1)
    eye, lpos = args[0], args[1]
    to_eye = _unit(eye - centroid)
    for lp in lpos:
        to_light = _unit(lp - centroid)
        for d in (_unit(to_light + to_eye), to_light):
            w.append(_aim(m, d)[:, None, :])
    bary = np.concatenate([np.broadcast_to(x, (len(faces), x.shape[-2], 3)) for x in w], axis=1)  # (K, S, 3)
    pts = np.einsum("ksj,kjc->ksc", bary, p).reshape(-1, 3)
    nrm = np.einsum("ksj,kjc->ksc", bary, m).reshape(-1, 3)
    s = margin(pts, nrm, *args).reshape(len(faces), -1).max(axis=1)
    sat = (s >= 0.0) | (ub - s < TIE)
    st.proven_by_samples += int((s >= 0.0).sum())
    note(faces[sat], np.maximum(s[sat], 0.0))  # a tie: 0
    done = [faces[sat]]
    todo = np.flatnonzero(~sat)
    st.refined += len(todo)
    if len(todo) == 0:
        return done[0]
    # branch and bound: nodes (owner face row, corner positions, raw corner normals, bound)
    owner = todo
    cp, cm, parent = p[todo], m[todo], ub[todo]
    decided = np.zeros(len(faces), dtype=bool)
    best = np.full(len(faces), -np.inf)  # saturated: the best hit; else the largest dropped bound
    lattice, tris = _lattice(SPLIT)
    kids = len(tris)
    depth = 0
    while len(owner) and depth < MAX_DEPTH:
        depth += 1
        cp = (lattice @ cp)[:, tris].reshape(-1, 3, 3)  # (R, points, 3) -> (R * kids, 3, 3)
        cm = (lattice @ cm)[:, tris].reshape(-1, 3, 3)
        owner = np.repeat(owner, kids)
        parent = np.repeat(parent, kids)
        st.nodes += len(owner)
        bound = np.minimum(_region_margin(cp, cm, args, TRIANGLES), parent)
        sample = margin((cp[:, 0] + cp[:, 1] + cp[:, 2]) / 3.0, cm[:, 0] + cm[:, 1] + cm[:, 2], *args)
        hit = (sample >= 0.0) | ((bound >= 0.0) & (bound - sample < TIE))
        decided[owner[hit]] = True
        if cert is not None:
            np.maximum.at(best, owner[bound < 0.0], bound[bound < 0.0])
            np.maximum.at(best, owner[hit], np.maximum(sample[hit], 0.0))
        keep = (bound >= 0.0) & ~decided[owner]
        owner, cp, cm, parent = owner[keep], cp[keep], cm[keep], bound[keep]
        crowded = np.bincount(owner, minlength=len(faces)) > FACE_NODES
        if crowded.any():  # a face whose normals nearly cancel along a line: counted saturated
            st.at_limit += int(crowded.sum())
            decided |= crowded
            best[crowded] = 0.0
            keep = ~crowded[owner]
            owner, cp, cm, parent = owner[keep], cp[keep], cm[keep], parent[keep]
    st.depth = max(st.depth, depth)
    if len(owner):  # undecided at the depth limit: counted saturated (never a miss)
        left = np.unique(owner)
        st.at_limit += len(left)
        decided[left] = True
        best[left] = 0.0
    note(faces[todo], best[todo])
    done.append(faces[decided])
    return np.concatenate(done)
