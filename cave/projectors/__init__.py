"""A wall's projector outputs: regions, keystone and mesh warps, blends, colour, crosstalk, test patterns.

Pure numpy maths; :mod:`wall_node.gl.present` runs the same formulas in one shader, and the
tests check the two against each other. A wall is drawn by one or more outputs (projectors),
each showing a region of the wall's eye image:

* :mod:`~cave.projectors.regions` -- regions of a wall's screen, their frusta and crops, coverage;
* :mod:`~cave.projectors.keystone` -- a keystone homography from four measured corners, mirroring;
* :mod:`~cave.projectors.warpmap` -- warp meshes, read and written as MPCDI warp maps (PFM);
* :mod:`~cave.projectors.mpcdi` -- VESA MPCDI packages (``.mpcdi``): read a region's warp,
  alpha and beta maps, write a wall's outputs as a package;
* :mod:`~cave.projectors.blend` -- blend weights where outputs overlap, blend-mask PNG checks,
  the colour an output sends (gain, black level, gamma);
* :mod:`~cave.projectors.outputs` -- :class:`OutputPlan`: a wall's outputs resolved into numbers;
* :mod:`~cave.projectors.crosstalk` -- subtractive stereo-crosstalk compensation (the GL pass's
  reference);
* :mod:`~cave.projectors.patterns` -- test patterns for aligning and checking the walls.

This package re-exports the names of the first six (what was ``cave/warp.py``).

Conventions
-----------
* A **region** is ``(x0, y0, x1, y1)``: fractions of a wall's width and height, origin at the
  wall's lower-left corner (``pa``), x right, y up, as seen from inside the CAVE.
* **Output coordinates** ``(u, v)`` are fractions of an output's framebuffer, origin lower-left,
  v up (OpenGL's window convention); **image coordinates** ``(s, t)`` are fractions of the eye
  image the output shows (its region, rendered), origin lower-left too.
* Keystones, warp meshes, mirroring, colour and blend masks: the docstrings of their modules.

May import: :mod:`cave.errors`, :mod:`cave.files` and :mod:`cave.geometry`.
"""

from cave.projectors.blend import (
    NO_OVERLAP,
    PNG_COLOUR_TYPES,
    PNG_SIGNATURE,
    REFERENCE_GAMMA,
    blend_weights,
    check_blend_mask,
    from_light,
    png_header,
    present_colour,
    to_light,
)
from cave.projectors.keystone import (
    UNIT_CORNERS,
    WARP_REACH,
    Keystone,
    apply_homography,
    homography,
    keystone,
    mirror_matrix,
    output_to_image,
)
from cave.projectors.mpcdi import (
    MpcdiRegion,
    PackageMap,
    PackageRegion,
    read_package,
    write_package,
)
from cave.projectors.outputs import (
    IDENTITY_TOLERANCE,
    WHOLE_WALL,
    OutputPlan,
    plan_outputs,
)
from cave.projectors.regions import (
    EDGE_TOLERANCE,
    FULL,
    Coverage,
    Region,
    WarpError,
    check_region,
    coverage,
    crop_matrix,
    intersect,
    region_basis,
    region_corners,
    region_from_metres,
    region_frustum,
    region_size,
    uncovered_box,
)
from cave.projectors.warpmap import (
    LAYOUTS,
    MAX_PFM_SIDE,
    WarpMap,
    WarpMesh,
    check_mesh,
    corners_from_cell_centres,
    mesh_from_homography,
    read_pfm,
    read_warp_map,
    write_pfm,
    write_warp_map,
)

__all__ = [
    "Coverage",
    "EDGE_TOLERANCE",
    "FULL",
    "IDENTITY_TOLERANCE",
    "Keystone",
    "LAYOUTS",
    "MAX_PFM_SIDE",
    "MpcdiRegion",
    "NO_OVERLAP",
    "OutputPlan",
    "PNG_COLOUR_TYPES",
    "PNG_SIGNATURE",
    "PackageMap",
    "PackageRegion",
    "REFERENCE_GAMMA",
    "Region",
    "UNIT_CORNERS",
    "WARP_REACH",
    "WHOLE_WALL",
    "WarpError",
    "WarpMap",
    "WarpMesh",
    "apply_homography",
    "blend_weights",
    "check_blend_mask",
    "check_mesh",
    "check_region",
    "corners_from_cell_centres",
    "coverage",
    "crop_matrix",
    "from_light",
    "homography",
    "intersect",
    "keystone",
    "mesh_from_homography",
    "mirror_matrix",
    "output_to_image",
    "plan_outputs",
    "png_header",
    "present_colour",
    "read_package",
    "read_pfm",
    "read_warp_map",
    "region_basis",
    "region_corners",
    "region_from_metres",
    "region_frustum",
    "region_size",
    "to_light",
    "uncovered_box",
    "write_package",
    "write_pfm",
    "write_warp_map",
]
