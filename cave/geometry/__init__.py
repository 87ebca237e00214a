"""The CAVE frame and what lives in it: poses, tracker samples, screens, projection, meshes.

Conventions are stated once here and in the modules (DESIGN §2): metres, right-handed, +y up,
origin on the floor at the CAVE's centre, the front wall toward -z; column vectors
(``p' = M @ p``); quaternions stored (x, y, z, w).

* :mod:`~cave.geometry.poses` -- quaternions, rotations, rigid transforms, the viewer's eyes;
* :mod:`~cave.geometry.samples` -- :class:`~cave.geometry.samples.TrackerSample`, one timed
  pose (and buttons, axes) from a sensor;
* :mod:`~cave.geometry.screens` -- screen rectangles (Kooima's ``pa``, ``pb``, ``pc``) and seams;
* :mod:`~cave.geometry.projection` -- the off-axis (generalised perspective) frustum of an eye;
* :mod:`~cave.geometry.outside` -- where a point is relative to the walls;
* :mod:`~cave.geometry.meshes` -- triangle meshes: the built-ins and files read through trimesh;
* :mod:`~cave.geometry.fit` -- calibration maths: tracker frame -> CAVE frame (Umeyama), the
  wand tip (pivot), head sensor -> eyes.

May import: :mod:`cave.errors` and :mod:`cave.files`.
"""
