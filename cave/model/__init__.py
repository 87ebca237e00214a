"""The paper's model (Watanabe & Makino, §2): the emphasised highlight and the eye switch.

* :mod:`~cave.model.highlight` -- §2.2: which faces of a metallic object saturate under Phong
  (the highlighted region), their neighbour faces, the darkening per object (Table 2);
* :mod:`~cave.model.saturation` -- the fast evaluator behind it: sample points, Phong colour,
  the saturated points;
* :mod:`~cave.model.color` -- RGB <-> HLS, and the darkening of the neighbour faces' lightness;
* :mod:`~cave.model.darkening` -- darkening tables from a study (fraction per reflectivity);
* :mod:`~cave.model.switching` -- §2.3: the line-of-sight angular velocity ω and the eye switch
  (one eye loses the highlight while the object moves fast).

May import: :mod:`cave.errors`, :mod:`cave.files` and :mod:`cave.geometry` (meshes). Not the
configuration, the wire, the application API or the study: those import the model.
"""
