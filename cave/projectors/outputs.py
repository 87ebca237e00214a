"""A wall's outputs resolved into numbers: :class:`OutputPlan`, what :mod:`wall_node.gl.present` draws.
"""


from dataclasses import dataclass

import numpy as np

from cave.projectors.blend import REFERENCE_GAMMA, blend_weights
from cave.projectors.keystone import Keystone, keystone, output_to_image
from cave.projectors.mpcdi import MpcdiRegion, PackageMap, read_package
from cave.projectors.regions import FULL, Region, WarpError, check_region, region_size
from cave.projectors.warpmap import WarpMap, WarpMesh, read_warp_map

#: The name of the one output a wall without ``outputs`` has.
WHOLE_WALL = "main"
#: A keystone this close to the identity (in every entry) is the identity.
IDENTITY_TOLERANCE = 1e-9


@dataclass(frozen=True)
class OutputPlan:
    """One output of a wall in numbers: what :mod:`wall_node.gl.present` draws."""

    name: str
    index: int
    region: Region
    size: tuple[int, int]  # the output's framebuffer (or window viewport), pixels
    window: tuple[int, int, int, int] | None  # x, y, w, h inside the wall's window, from its top-left
    to_image: np.ndarray | None  # 3x3 output (u, v) -> image (s, t), keystone and mirror; None: identity
    mesh: WarpMesh | None  # a warp map (mirror applied to (u, v) before it); None: no mesh
    mirror: tuple[bool, bool]
    blend: str  # "auto", "none" or a mask image path
    regions: tuple[Region, ...]  # every output's region of the wall (for auto blending)
    wall_size_m: tuple[float, float]
    exponent: float = 1.0
    gain: tuple[float, float, float] = (1.0, 1.0, 1.0)
    gamma: float = REFERENCE_GAMMA
    black: float = 0.0
    alpha: PackageMap | None = None  # an MPCDI alpha map: weights over the output's pixels, replacing blend
    beta: PackageMap | None = None  # an MPCDI beta map: black level per output pixel, replacing black

    @property
    def plain_geometry(self) -> bool:
        """No keystone, mesh or mirror: each output pixel is the image pixel under it."""
        return self.to_image is None and self.mesh is None

    def weights(self, image_size: tuple[int, int], read_image=None) -> np.ndarray | None:
        """Blend weights over an eye image of ``image_size`` (rows bottom up), or None: all 1.

        A mask image is read by ``read_image(path, size)`` (the core reads no images:
        :func:`wall_node.gl.present.read_blend_image`).
        """
        if self.blend == "none" or self.alpha is not None:
            return None
        if self.blend == "auto":
            w = blend_weights(self.regions, self.index, image_size, self.wall_size_m, self.exponent)
        elif read_image is None:
            raise WarpError(f"output {self.name}: a blend mask image needs an image reader")
        else:
            w = np.asarray(read_image(self.blend, image_size), dtype=np.float64)
        return None if bool((w >= 1.0).all()) else w

    def output_maps(self, read_png) -> tuple[np.ndarray | None, np.ndarray | None]:
        """An MPCDI package's alpha (weights in light) and beta (black level, light) over the output's
        pixels (h, w; rows bottom up), each None where absent (or all 1, all 0). ``read_png(bytes,
        name, size)`` decodes a grey PNG to values in [0, 1] (:func:`wall_node.gl.present.read_png_map`)."""
        alpha = None if self.alpha is None else self.alpha.light(read_png, self.size)
        beta = None if self.beta is None else self.beta.light(read_png, self.size)
        return (None if alpha is None or bool((alpha >= 1.0).all()) else alpha,
                None if beta is None or not bool((beta > 0.0).any()) else beta)  # fmt: skip

    def plain_colour(self, weights: np.ndarray | None) -> bool:
        """Gain 1, black 0, no blend and gamma 2.2: the values pass unchanged."""
        return (weights is None and self.black == 0.0 and self.alpha is None and self.beta is None and tuple(self.gain) == (1.0, 1.0, 1.0)
                and self.gamma == REFERENCE_GAMMA)  # fmt: skip


def plan_outputs(wall, scale: tuple[float, float] = (1.0, 1.0)) -> tuple[OutputPlan, ...]:
    """Every output of ``wall`` (a :class:`cave.config.Wall`), sizes scaled by ``scale``.

    A wall without ``outputs`` has one, :data:`WHOLE_WALL`, of the wall's resolution, covering it.
    An output whose warp is an MPCDI package region (:class:`~cave.projectors.mpcdi.MpcdiRegion`)
    gets its mesh, alpha and beta maps, and (without ``resolution`` or ``window``) its pixels.
    Raises :class:`WarpError` for a warp map or package that cannot be read.
    """
    basis = wall.basis
    size_m = (basis.width, basis.height)
    sx, sy = scale

    def scaled(size: tuple[int, int]) -> tuple[int, int]:
        return (max(1, round(size[0] * sx)), max(1, round(size[1] * sy)))

    if not wall.outputs:
        return (OutputPlan(WHOLE_WALL, 0, FULL, scaled(tuple(wall.resolution)), None, None, None, (False, False),
                           "none", (FULL,), size_m),)  # fmt: skip
    regions = tuple(check_region(o.region) for o in wall.outputs)
    plans = []
    for i, o in enumerate(wall.outputs):
        package = read_package(o.warp.path, o.warp.region, o.warp.layout) if isinstance(o.warp, MpcdiRegion) else None
        if o.resolution is not None:
            size = scaled(tuple(o.resolution))
        elif package is not None:
            size = scaled(package.size)
        elif o.window is not None:
            size = scaled(tuple(o.window[2:]))
        else:
            size = scaled(region_size(o.region, tuple(wall.resolution)))
        mirror = ("x" in o.mirror, "y" in o.mirror)
        mesh, h = None, None
        if isinstance(o.warp, WarpMap):
            mesh = read_warp_map(o.warp.path, o.warp.layout)
        elif package is not None:
            mesh = package.mesh
        elif isinstance(o.warp, Keystone):
            h = keystone(o.warp.corners)
        to_image = None
        if mesh is None and (h is not None or any(mirror)):
            to_image = output_to_image(h, *mirror)
            if np.abs(to_image - np.eye(3)).max() <= IDENTITY_TOLERANCE:
                to_image = None
        plans.append(OutputPlan(o.name, i, regions[i], size, o.window, to_image, mesh, mirror, o.blend, regions,
                                size_m, o.blend_exponent, tuple(o.gain), o.gamma, o.black_level,
                                package.alpha if package else None, package.beta if package else None))  # fmt: skip
    return tuple(plans)
