"""The configuration schema: one frozen dataclass per section of ``walls.yaml``.

This module is the schema, written once. Each field's default is the YAML default. The
field's ``metadata`` holds its bounds and choices, and :mod:`cave.config.sections` reads them, so
a key, its default and its bounds are each written once. Metadata keys:

* ``lo`` / ``hi``: inclusive bounds of a number, an integer (``lo`` only) or each vector entry;
* ``positive``: a number must be > 0;
* ``choices``: the strings a text field may take (enum fields take their enum's values);
* ``path``: a file or folder, resolved against the config file's folder when relative;
* ``yaml``: ``False`` for fields that are not keys of the file (``Config.path``, ``warnings``);
* ``default``: the YAML default of a field the constructor requires (``Config.version``).

Units: metres, seconds, radians unless a field says otherwise (``rotate_deg``,
``barrier_timeout_ms``). Coordinates are in the CAVE frame described in :mod:`cave.geometry.screens`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

from cave.errors import CaveError
from cave.geometry.curved import CylinderSurface, MeshSurface, SphereSurface
from cave.geometry.screens import ScreenBasis, screen_basis
from cave.model.disparity import MODES as HIGHLIGHT_MODES
from cave.projectors.keystone import Keystone
from cave.projectors.mpcdi import MpcdiRegion
from cave.projectors.warpmap import WarpMap

Vec3 = tuple[float, float, float]

#: The most lights the renderer draws (its shaders' light arrays have this size); more are refused.
MAX_LIGHTS = 8
SOURCES = ("replay", "fastrak", "isense", "flock", "dtrack", "vrpn", "natnet", "server", "simulator")
DISPLAYS = ("window", "headless")
MIRRORS = ("none", "x", "y", "xy")
FILTER_KINDS = ("none", "one_euro")
#: cpu sample points: the three of the paper, ``grid:K`` (K*K barycentric points per face, K 1..16) and
#: ``exact`` (any point of the triangle, with the display's interpolated normal: cave.model.exact).
SAMPLE_POINTS = ("centroid", "vertices", "vertices+centroid", *(f"grid:{k}" for k in range(1, 17)), "exact")
CLASSIFY_MODES = ("cpu", "gpu")
COVERAGES = ("visible", "all")
NAV_MODES = ("none", "fly", "walk")  # navigation.mode
BUILTIN_MESHES = ("builtin:torus", "builtin:ring", "builtin:beads", "builtin:sphere", "builtin:cube")


class Eye(StrEnum):
    """An eye a wall renders; equal to its name as a string (``Eye.LEFT == "left"``)."""

    LEFT = "left"
    RIGHT = "right"
    CENTRE = "centre"


class StereoMode(StrEnum):
    """How a wall's window shows its eyes; equal to the YAML value (``StereoMode.MONO == "mono"``)."""

    QUAD_BUFFER = "quad_buffer"  # left eye to GL_BACK_LEFT, right to GL_BACK_RIGHT
    FRAME_SEQUENTIAL = "frame_sequential"  # one eye per swap, by the master's frame parity
    SIDE_BY_SIDE = "side_by_side"  # left eye in the left half of the window
    MONO = "mono"  # the centre eye only


STEREO_MODES = tuple(m.value for m in StereoMode)


class ConfigError(CaveError, ValueError):
    """A configuration file could not be used; ``errors`` holds one line per problem."""

    def __init__(self, errors: list[str]):
        self.errors = list(errors)
        super().__init__("\n".join(self.errors))


def _m(**metadata) -> dict:
    return metadata


@dataclass(frozen=True)
class Viewer:
    eye_separation: float = field(default=0.064, metadata=_m(positive=True))  # m; distance between the two eyes
    head_to_eyes: Vec3 = (0.0, -0.08, -0.05)  # eye midpoint in the head sensor's frame, m
    outside_margin: float = field(default=0.3, metadata=_m(lo=0.0))  # m; a head farther outside is reported
    protect_distance: float = field(default=0.0, metadata=_m(lo=0.0, hi=2.0))  # m; a wall shows the protector grid while the head, an eye or the wand is this close to its screen (0 = off)


@dataclass(frozen=True)
class Calibration:
    """Tracker frame -> CAVE frame: ``p_cave = R @ p_tracker + translate``.

    ``R = Rz(z) @ Ry(y) @ Rx(x)`` for ``rotate_deg = [x, y, z]`` (x applied first).
    """

    translate: Vec3 = (0.0, 0.0, 0.0)  # m; the tracker origin in the CAVE frame
    rotate_deg: Vec3 = (0.0, 0.0, 0.0)  # degrees; rotation [x, y, z] of the tracker frame, R = Rz Ry Rx
    scale: float = field(default=1.0, metadata=_m(positive=True))  # tracker units -> metres (0.0254 for inches)


@dataclass(frozen=True)
class FilterConfig:
    kind: str = field(default="none", metadata=_m(choices=FILTER_KINDS))  # pose filter (one_euro: Casiez et al. 2012)
    min_cutoff: float = field(default=1.0, metadata=_m(positive=True))  # Hz; one-euro cutoff at rest
    beta: float = field(default=0.5, metadata=_m(lo=0.0))  # cutoff slope per (m/s)
    d_cutoff: float = field(default=1.0, metadata=_m(positive=True))  # Hz; cutoff of the speed estimate


@dataclass(frozen=True)
class Vrpn:
    """A VRPN server and the devices of the head and the wand on it (one server often serves both).

    In YAML, ``tracking.vrpn`` is either this mapping or just the address string.
    """

    address: str = "Tracker0@127.0.0.1:3883"  # DEVICE@HOST[:PORT]; tcp://HOST:PORT forms too
    head: str = ""  # vrpn_Tracker device of the head ("" = the address's device)
    wand: str = ""  # vrpn_Tracker device of the wand pose ("" = the address's device)
    buttons: str = ""  # vrpn_Button device of the wand ("" = none)
    axes: str = ""  # vrpn_Analog device of the wand's joystick ("" = none)


@dataclass(frozen=True)
class Natnet:
    """OptiTrack Motive's NatNet stream (3.x and 4.x); rigid bodies are sensors by their streaming id (docs/tracking.md)."""

    server: str = "127.0.0.1"  # Motive's host: NAT_CONNECT goes to its command port (unicast: the stream follows; multicast: its version and clock only); "" = none (multicast only, the layout found from the frames)
    mode: str = field(default="multicast", metadata=_m(choices=("multicast", "unicast")))  # Motive's Streaming setting "Transmission Type"
    multicast_group: str = "239.255.42.99"  # multicast: the group Motive sends to (its default)
    command_port: int = field(default=1510, metadata=_m(lo=1))  # Motive's command port (its default)
    data_port: int = field(default=1511, metadata=_m(lo=1))  # multicast: the data port (Motive's default)
    interface: str = "0.0.0.0"  # the local address on Motive's network: the group is joined and the command socket bound there
    version: str = field(default="auto", metadata=_m(choices=("auto", "3.0", "3.1", "4.0", "4.1", "4.2", "4.3", "4.4")))  # the bitstream version; auto = from SERVERINFO, else found from the frames' layout
    stamp: str = field(default="exposure", metadata=_m(choices=("exposure", "arrival")))  # sample time: the cameras' mid-exposure (arrival minus Motive's latency) or the arrival


@dataclass(frozen=True)
class Tracking:
    source: str = field(default="replay", metadata=_m(choices=SOURCES))  # where poses come from
    port: str = "/dev/ttyUSB0"  # any pyserial URL: /dev/..., loop://, socket://host:port
    baudrate: int = field(default=115200, metadata=_m(lo=300))  # bit/s; serial trackers
    format: str = field(default="binary", metadata=_m(choices=("ascii", "binary")))  # FASTRAK / IS-900 output format
    log: str = field(default="", metadata=_m(path=True))  # replay file; "" = the bundled demo log
    server: str = "tcp://127.0.0.1:5560"  # the tracking server's SAMPLE publisher
    udp_port: int = field(default=5000, metadata=_m(lo=1))  # DTrack's UDP port
    vrpn: Vrpn = Vrpn()
    natnet: Natnet = Natnet()
    sensors: dict[str, int] = field(default_factory=lambda: {"head": 1, "wand": 2})  # role -> station
    tracker_to_cave: Calibration = Calibration()
    wand_to_tip: Vec3 = (0.0, 0.0, 0.0)  # tip in the wand sensor's frame, m
    filter: FilterConfig = FilterConfig()
    predict_s: float = field(default=0.0, metadata=_m(lo=0.0, hi=0.2))  # s of pose prediction
    watchdog_s: float = field(default=1.0, metadata=_m(positive=True))  # s; a serial tracker silent this long is re-initialised
    stale_s: float = field(default=0.5, metadata=_m(positive=True))  # s; older head samples flag a frame stale
    silent_warn_s: float = field(default=3.0, metadata=_m(positive=True))  # s; a silent source is warned about
    reconnect_max_s: float = field(default=10.0, metadata=_m(positive=True))  # s; longest reconnection wait


@dataclass(frozen=True)
class Security:
    curve: bool = False  # CurveZMQ on the master's sockets; needs both keys below
    master_key: str = field(default="", metadata=_m(path=True))  # "<dir>/master": master.key(_secret)
    wall_keys: str = field(default="", metadata=_m(path=True))  # folder of "<wall>.key(_secret)"
    plaintext: bool = False  # bind beyond loopback without curve anyway (the master; `cave track --publish`, which has no curve): anyone on that network can then speak for any wall; off, such a start is refused


@dataclass(frozen=True)
class Cluster:
    master: str = "tcp://127.0.0.1:5550"  # FRAME/SWAP publisher (the master binds here)
    ready: str = "tcp://127.0.0.1:5551"  # READY collector (the master binds here)
    frame_rate: float = field(default=60.0, metadata=_m(lo=1.0, hi=1000.0))  # Hz; the master's frame clock (the display rate for frame-sequential walls)
    barrier_timeout_ms: float = field(default=200.0, metadata=_m(lo=1.0, hi=60000.0))  # ms; a wall that has not answered READY by then is left out
    max_message_bytes: int = field(default=1 << 20, metadata=_m(lo=4096))  # bytes; larger messages are refused by every receiving socket
    security: Security = Security()
    readmit_frames: int = field(default=10, metadata=_m(lo=1))  # a dropped wall must meet the barrier this often
    readmit_frames_max: int = field(default=640, metadata=_m(lo=1))  # the count doubles per drop, up to this
    swap_group: int = field(default=0, metadata=_m(lo=0))  # GLX_NV_swap_group group every wall window joins (0 = none: the software barrier alone)
    swap_barrier: int = field(default=0, metadata=_m(lo=0))  # swap barrier the group binds to, linking the nodes' swaps (0 = none; needs swap_group)


@dataclass(frozen=True)
class DarkeningTable:
    """``highlight.darkening: {from_study: FILE}``: darkening per reflectivity from a study (cave.model.darkening)."""

    from_study: str = field(default="", metadata=_m(path=True))  # the darkening table file (`cave study report`)
    points: tuple[tuple[float, float], ...] = field(default=(), metadata=_m(yaml=False))  # (reflectivity, fraction) read from it


@dataclass(frozen=True)
class HighlightConfig:
    threshold_omega: float = field(default=2.0 * math.pi, metadata=_m(positive=True))  # rad/s; above this line-of-sight angular velocity one eye loses the highlight (paper: 2 pi)
    switch_step: float = field(default=0.2, metadata=_m(positive=True))  # s; the eyes alternate every step (paper: 0.2 s)
    darkening: float | DarkeningTable | None = field(default=None, metadata=_m(lo=0.0, hi=1.0))  # None = "auto" (Table 2); {from_study: FILE} = a study's table
    neighbour_rings: int = field(default=1, metadata=_m(lo=0))  # edge-adjacency rings around highlighted faces that are darkened
    sample_points: str = field(default="vertices+centroid", metadata=_m(choices=SAMPLE_POINTS))  # where a face is tested for saturation
    classify: str = field(default="cpu", metadata=_m(choices=CLASSIFY_MODES))  # cpu: at sample_points; gpu: every fragment the eye sees, in the display's shader (wall_node.gl.classify)
    coverage: str = field(default="visible", metadata=_m(choices=COVERAGES))  # gpu only; visible: faces the eye sees; all: plus a cpu pass at sample_points for every face
    omega_min_dt: float = field(default=0.005, metadata=_m(lo=0.0, hi=1.0))  # s; shorter intervals accumulate
    hysteresis: float = field(default=0.0, metadata=_m(lo=0.0, hi=0.99))  # fraction of the threshold
    whole_steps: bool = True  # switching lasts whole switch_steps (see cave.model.switching)
    omega_tau: float = field(default=0.0, metadata=_m(lo=0.0, hi=5.0))  # s; smoothing of omega, 0 = none
    mode: str = field(default="switch", metadata=_m(choices=HIGHLIGHT_MODES))  # where each eye's specular term comes from: switch (the paper: one eye loses the highlight above threshold_omega), binocular (each eye's own, never suppressed), microdisparity (a viewpoint toward the eyes' midpoint), zero_disparity (the midpoint for both) (cave.model.disparity)
    microdisparity: float = field(default=0.5, metadata=_m(lo=0.0, hi=1.0))  # mode microdisparity: the fraction of the eyes' highlight disparity kept (0 = zero_disparity, 1 = binocular)


@dataclass(frozen=True)
class Material:
    diffuse: Vec3 = field(default=(0.7, 0.7, 0.7), metadata=_m(lo=0.0, hi=1.0))  # linear RGB; diffuse reflectivity (the paper's A 0.7, B 0.5, C 0.3)
    specular: Vec3 = field(default=(1.0, 1.0, 1.0), metadata=_m(lo=0.0, hi=1.0))  # linear RGB; specular reflectivity ([0, 0, 0]: matte, never classified)
    shininess: float = field(default=60.0, metadata=_m(lo=0.0))  # Phong exponent
    ambient: Vec3 = field(default=(0.0, 0.0, 0.0), metadata=_m(lo=0.0, hi=1.0))  # linear RGB; ambient term

    @property
    def has_specular(self) -> bool:
        return max(self.specular) > 0.0


@dataclass(frozen=True)
class SceneObject:
    name: str  # unique; names the object in logs, stats and the FRAME
    mesh: str  # "builtin:torus" / "builtin:sphere" or a path resolved against the config file
    position: Vec3 = (0.0, 1.2, -0.5)  # m, CAVE frame
    rotate_deg: Vec3 = (0.0, 0.0, 0.0)  # degrees, x then y then z
    scale: float = field(default=1.0, metadata=_m(positive=True))  # uniform scale of the mesh (mesh units -> metres)
    material: Material = Material()
    grab_radius: float = field(default=0.3, metadata=_m(lo=0.0))  # m; the wand tip grabs the object within this distance of its centre


@dataclass(frozen=True)
class Light:
    position: Vec3  # m, CAVE frame
    intensity: Vec3 = field(default=(1.0, 1.0, 1.0), metadata=_m(lo=0.0))  # linear RGB; light intensity per channel


@dataclass(frozen=True)
class Scene:
    objects: tuple[SceneObject, ...] = ()
    lights: tuple[Light, ...] = ()  # at most MAX_LIGHTS
    background: Vec3 = field(default=(0.05, 0.05, 0.08), metadata=_m(lo=0.0, hi=1.0))  # linear RGB; the clear colour of every wall


@dataclass(frozen=True)
class Corners:
    """A wall's screen as seen from inside the CAVE (m, CAVE frame)."""

    lower_left: Vec3  # m; corner pa, as seen from inside the CAVE
    lower_right: Vec3  # m; corner pb
    upper_left: Vec3  # m; corner pc


#: ``outputs[].warp``: keystone corners, a warp map file, a region of an MPCDI package, or none
#: (None; ``""`` or absent in YAML)
Warp = Keystone | WarpMap | MpcdiRegion | None


@dataclass(frozen=True)
class Output:
    """One projector output of a wall: the region of the wall it shows, its warp, blend and colour (cave.projectors)."""

    name: str  # unique within the wall; names the output's images (frame<N>_<output>_<eye>.png) and logs
    region: tuple[float, float, float, float] = field(default=(0.0, 0.0, 1.0, 1.0), metadata=_m(lo=0.0, hi=1.0))  # x0, y0, x1, y1 as fractions of the wall's width and height from its lower-left corner; overlaps allowed
    resolution: tuple[int, int] | None = None  # pixels, width x height of the output; None = the region's share of the wall's resolution
    host: str = ""  # the render node that drives this output ("" = the wall's host; another host is refused: not supported yet)
    monitor: int = field(default=-1, metadata=_m(lo=-1))  # the monitor (glfw index) of a full-screen window of its own (-1 = none: a part of the wall's window unless window is set)
    window: tuple[int, int, int, int] | None = None  # x, y, width, height (pixels) of a window of its own, on the desktop from its top-left; None = full screen on monitor, or the region's part of the wall's window
    warp: Keystone | WarpMap | MpcdiRegion | None = None  # keystone: four [u, v] output positions (fractions, lower-left origin) of the image's lower-left, lower-right, upper-right, upper-left corners; or an MPCDI warp map (PFM) path (layout: cave, the default, or mpcdi); or a region of an MPCDI package (its warp, alpha and beta maps; docs/projectors.md); "" or absent = none
    mirror: str = field(default="none", metadata=_m(choices=MIRRORS))  # flip the output for rear projection: none, x, y or xy
    blend: str = "auto"  # auto: ramps made from the overlaps with the other outputs; none; or a grey PNG of weights in light
    blend_exponent: float = field(default=1.0, metadata=_m(positive=True))  # shape of the auto ramps (1 = linear in light)
    black_level: float = field(default=0.0, metadata=_m(lo=0.0, hi=0.5))  # fraction of full light added where this output overlaps no other (matches the overlaps' doubled black)
    gain: Vec3 = field(default=(1.0, 1.0, 1.0), metadata=_m(lo=0.0, hi=4.0))  # linear RGB; light multiplier per channel, to match projectors' brightness
    gamma: float = field(default=2.2, metadata=_m(lo=1.0, hi=4.0))  # the projector's own display gamma (values are made for 2.2)
    luminance: tuple[float, float] | None = field(default=None, metadata=_m(lo=0.0))  # cd/m²; measured peak white and black of this output (cave calibrate photometric), recorded in study results; None = not measured
    surface_points: str = field(default="", metadata=_m(path=True))  # a curved wall's output calibrated to its screen: a PFM grid of the CAVE point each node over the output's image shows (docs/curved-screens.md); "" = from the surface and the region


@dataclass(frozen=True)
class Wall:
    name: str  # unique; the wall process is started as `cave wall NAME`
    corners: Corners
    resolution: tuple[int, int]  # pixels, width x height
    display: str = field(default="headless", metadata=_m(choices=DISPLAYS))  # window on a projector, or offscreen images
    stereo: StereoMode = StereoMode.QUAD_BUFFER
    host: str = "localhost"  # the render node that runs this wall (cave launch)
    monitor: int = field(default=0, metadata=_m(lo=0))  # the monitor (glfw index) of the full-screen window
    window: tuple[int, int, int, int] | None = None  # x, y, width, height (pixels); None = full screen
    swap_eyes: bool = False  # show each eye's image where the other eye's goes (glasses or emitter with the eyes swapped)
    crosstalk: tuple[float, float] = field(default=(0.0, 0.0), metadata=_m(lo=0.0, hi=0.5))  # fractions of luminance leaking left into right and right into left, compensated (cave.projectors.crosstalk); [0, 0] = off
    outputs: tuple[Output, ...] = ()  # the projector outputs that show the wall; () = one output covering the whole wall
    surface: CylinderSurface | SphereSurface | MeshSurface | None = None  # a curved screen (docs/curved-screens.md); output (u, v) runs along a cylinder's angle and height, a sphere's azimuth and elevation, or a mesh's texture coordinates; absent = planar (corners)

    @property
    def basis(self) -> ScreenBasis:
        c = self.corners
        return screen_basis(c.lower_left, c.lower_right, c.upper_left)

    @property
    def eyes(self) -> tuple[Eye, ...]:
        """The eyes this wall renders: a mono wall renders only the centre eye."""
        return (Eye.CENTRE,) if self.stereo == StereoMode.MONO else (Eye.LEFT, Eye.RIGHT)


@dataclass(frozen=True)
class Render:
    near: float = field(default=0.05, metadata=_m(positive=True))  # m; the near plane's distance from the eye at most: it comes nearer, down to 1 mm, where a visible object does
    far: float = field(default=100.0, metadata=_m(positive=True))  # m; must exceed near; a far plane only on a GL without glClipControl (then moved out to the farthest visible object); with it there is none
    msaa: int | None = field(default=None, metadata=_m(lo=0))  # samples: 0, 1, 2, 4, 8 or 16
    overlay: bool = False  # the statistics overlay on every wall (frame number, fps, barrier wait, sample age, swap spread); a wall window's O key flips it


@dataclass(frozen=True)
class App:
    """The application the CAVE runs (``cave.app``); the built-in highlight viewer when ``name`` is empty."""

    name: str = ""  # "MODULE:CLASS" or "FILE.py:CLASS" (a path resolved against the config file); "" = the built-in highlight viewer
    options: dict[str, Any] = field(default_factory=dict)  # free-form JSON values handed to the application as app.options
    max_payload_bytes: int = field(default=65536, metadata=_m(lo=256, hi=1 << 19))  # bytes; largest application payload (state and events) one FRAME carries
    seed: int = field(default=-1, metadata=_m(lo=-1, hi=(1 << 63) - 1))  # the session's random seed: each frame's seed (Update.rng, AppFrame.rng) is a hash of it and the frame number; -1 = a new one per session (logged)


@dataclass(frozen=True)
class Navigation:
    """Where the world (the scene's coordinates) sits in the CAVE, and the wand tools that move it (cave.frame.navigation, docs/navigation.md)."""

    mode: str = field(default="none", metadata=_m(choices=NAV_MODES))  # joystick travel: none, fly (axis 1 along the wand's pointing direction) or walk (axis 1 on the floor plane, axis 0 turns)
    speed: float = field(default=1.0, metadata=_m(lo=0.0, hi=1000.0, unit="m/s"))  # travel speed at full joystick deflection (CAVE metres, whatever the scale)
    turn_rate: float = field(default=45.0, metadata=_m(lo=0.0, hi=720.0, unit="degrees/s"))  # walk: turn rate at full deflection of axis 0 (+1 turns right)
    dead_zone: float = field(default=0.1, metadata=_m(lo=0.0, hi=0.95))  # fraction; joystick deflections up to this count as centred
    grab_world_button: int = field(default=-1, metadata=_m(lo=-1))  # wand button (bit, 1..31) that makes the world follow the wand while held (-1 = off; 0 is the object grab)
    scale_button: int = field(default=-1, metadata=_m(lo=-1))  # wand button (1..31) that scales the world about the wand tip while held (-1 = off)
    reset_button: int = field(default=-1, metadata=_m(lo=-1))  # wand button (1..31) whose press puts the world back at the initial transform (-1 = off)
    scale_rate: float = field(default=2.0, metadata=_m(lo=0.0, hi=100.0, unit="1/m"))  # raising the tip 1 m with the scale button held multiplies the scale by e^scale_rate
    scale_min: float = field(default=0.01, metadata=_m(lo=1e-6, hi=1e6))  # smallest scale the scale tool reaches (CAVE metres per world unit)
    scale_max: float = field(default=100.0, metadata=_m(lo=1e-6, hi=1e6))  # largest scale the scale tool reaches
    translate: Vec3 = field(default=(0.0, 0.0, 0.0), metadata=_m(lo=-1e9, hi=1e9))  # m; initial transform: where the world's origin sits in the CAVE frame
    rotate_deg: Vec3 = (0.0, 0.0, 0.0)  # degrees; initial rotation [x, y, z] of the world in the CAVE frame, R = Rz Ry Rx
    scale: float = field(default=1.0, metadata=_m(lo=1e-6, hi=1e6))  # initial scale: CAVE metres per world unit (world -> CAVE = T(translate) R S(scale))


@dataclass(frozen=True)
class ExtraViewer:
    """A viewer besides the head-tracked one (docs/viewers.md): a second tracked person or a fixed audience head.

    Its views are drawn on request (``cave view --viewer NAME``), never on the walls, which follow
    the head; the master runs the eye switch of every object for it too (``Frame.viewers``).
    Names are unique, usable as file names and neither ``head`` nor ``main``; ``sensor`` is a
    role of ``tracking.sensors`` other than ``head``; at most ``cave.wire.protocol.MAX_VIEWERS`` of them.
    """

    name: str  # unique; `cave view --viewer NAME` and the FRAME name the viewer by it
    sensor: str = ""  # tracking role (a key of tracking.sensors, e.g. viewer2) whose samples move this viewer's head; "" = a fixed head at position and rotate_deg
    position: Vec3 = (0.0, 1.65, 0.5)  # m, CAVE frame; the fixed head (sensor ""), where a head sensor would be
    rotate_deg: Vec3 = (0.0, 0.0, 0.0)  # degrees; the fixed head's rotation [x, y, z], R = Rz Ry Rx (all 0: looking at the front wall, toward -z)
    eye_separation: float = field(default=0.064, metadata=_m(positive=True))  # m; distance between this viewer's eyes
    head_to_eyes: Vec3 = (0.0, -0.08, -0.05)  # eye midpoint in this viewer's head frame, m


@dataclass(frozen=True)
class Config:
    version: int = field(metadata=_m(default=1))  # this cave reads version 1
    units: str = field(metadata=_m(default="m", choices=("m",)))  # length unit of the file (metres only)
    viewer: Viewer
    tracking: Tracking
    cluster: Cluster
    highlight: HighlightConfig
    scene: Scene
    walls: tuple[Wall, ...]
    render: Render = Render()
    app: App = App()
    navigation: Navigation = Navigation()  # the world in the CAVE: navigation transform and wand tools
    viewers: tuple[ExtraViewer, ...] = ()  # extra viewers (docs/viewers.md): a second tracked head or a fixed audience head, drawn on request by `cave view`
    path: str = field(default="", metadata=_m(yaml=False))  # the file it was read from
    warnings: tuple[str, ...] = field(default=(), metadata=_m(yaml=False))

    def wall(self, name: str) -> Wall:
        for wall in self.walls:
            if wall.name == name:
                return wall
        names = ", ".join(w.name for w in self.walls)
        raise ConfigError([f"walls: no wall named {name!r} (configured: {names})"])
