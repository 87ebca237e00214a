"""Where each eye's specular term is computed from: the paper's model and its rivals (``highlight.mode``).

A specular highlight is view dependent: seen from two eyes it sits on two different points of
the surface, and this *highlight disparity* is one of the cues of gloss. The paper (Watanabe &
Makino) keeps the true highlight in both eyes while the object turns slowly and removes it from
one eye, alternately, when the line-of-sight angular velocity exceeds 2π rad/s. The literature
has rivals; each is a ``highlight.mode``, so one study design can compare them on the same
participants (``conditions: {mode: [...]}``):

* ``switch`` -- the paper: each eye's specular term from that eye; above the threshold one eye is
  drawn without the highlight, alternating every ``switch_step``.
* ``binocular`` -- physical highlight disparity: each eye's specular term from that eye, never
  suppressed.
* ``microdisparity`` -- reduced highlight disparity (Templin et al. 2012, "Highlight
  microdisparity for improved gloss depiction"): each eye's specular term from a viewpoint
  moved toward the eyes' midpoint, ``mid + k (eye - mid)`` with ``k = highlight.microdisparity``
  (0.5: half the disparity), never suppressed.
* ``zero_disparity`` -- the highlight at zero disparity: both eyes' specular terms from the
  midpoint (the highlight lies on the same surface point for both eyes, so it has the surface's
  disparity), never suppressed.

Only the specular term's view vector ``V`` moves; the diffuse term, the projection and the
visibility stay each eye's own. The classification of saturated faces uses the same viewpoint
(:func:`specular_viewpoint`), so the emphasis is computed for the image each eye is shown.
"""

from __future__ import annotations

import numpy as np

MODES = ("switch", "binocular", "microdisparity", "zero_disparity")
#: modes whose specular viewpoint is not the eye itself (the shaders' ``SPECULAR_EYE``)
MOVED = ("microdisparity", "zero_disparity")


def suppresses(mode: str) -> bool:
    """Whether the mode removes the highlight from one eye above the ω threshold (the paper's only)."""
    return mode == "switch"


def specular_viewpoint(mode: str, eye, left, right, k: float = 0.5) -> np.ndarray:
    """The point each eye's specular term is computed from (CAVE frame, m): ``eye`` itself for
    switch and binocular; toward the midpoint of ``left`` and ``right`` for the others."""
    e = np.asarray(eye, dtype=np.float64)
    if mode not in MOVED:
        if mode not in MODES:
            raise ValueError(f"unknown highlight.mode {mode!r} (one of {', '.join(MODES)})")
        return e
    mid = 0.5 * np.asarray(left, dtype=np.float64) + 0.5 * np.asarray(right, dtype=np.float64)
    if mode == "zero_disparity":
        return mid
    return mid + float(k) * (e - mid)
