# A three-wall CAVE like the paper's ChuoCAVE: front, left and right walls, 3 m x 2.4 m each,
# meeting at right angles, stereo on every wall. Coordinates: CAVE frame, metres, +y up,
# origin on the floor at the centre, the user faces the front wall (toward -z).
# Every process (cave run, cave master, cave wall NAME, cave track) reads this same file.
#
# A key left out takes its default; the lines "# key: value" below name the optional keys with
# their defaults (the schema and its bounds: cave/config/model.py). `cave check --dump` prints
# every key with the value it takes. Units: metres, seconds, radians unless a key says otherwise.
version: 1
units: m

viewer:
  eye_separation: 0.064              # m
  head_to_eyes: [0.0, -0.08, -0.05]  # eye midpoint in the head sensor's frame, m
  # outside_margin: 0.3              # m; a head farther than this outside the walls is reported
  # protect_distance: 0.0            # m; a wall shows a grid while the head or wand is this close (0 = off)

tracking:
  source: replay                     # replay | fastrak | isense | flock | dtrack | vrpn | natnet | server | simulator
  log: demo_tracklog.jsonl           # the bundled recorded session (relative to this file)
  port: /dev/ttyUSB0                 # any pyserial URL: /dev/..., loop://, socket://host:port
  baudrate: 115200
  format: binary                     # FASTRAK / IS-900 output format: ascii | binary
  sensors: {head: 1, wand: 2}        # station number of each role
  tracker_to_cave: {translate: [0, 0, 0], rotate_deg: [0, 0, 0], scale: 1.0}
  wand_to_tip: [0.0, 0.0, -0.10]     # wand tip in the wand sensor's frame, m
  filter: {kind: none}               # none | one_euro (min_cutoff Hz, beta, d_cutoff Hz)
  # server: tcp://127.0.0.1:5560     # source server: the tracking server's SAMPLE publisher
  # udp_port: 5000                   # source dtrack: the UDP port DTrack sends to
  # vrpn: Tracker0@127.0.0.1:3883    # source vrpn: DEVICE@HOST[:PORT], or a mapping of address
  #                                  # and the head, wand, buttons and axes device names
  # natnet: {server: 127.0.0.1, mode: multicast}  # source natnet: Motive's host and Transmission Type
  #                                  # (and multicast_group, ports, interface, version: docs/tracking.md)
  # predict_s: 0.0                   # s of pose prediction, 0..0.2
  # watchdog_s: 1.0                  # s; a serial tracker silent this long is reopened
  # stale_s: 0.5                     # s; a frame whose newest head sample is older is flagged stale
  # silent_warn_s: 3.0               # s; a source that delivers nothing this long is warned about
  # reconnect_max_s: 10.0            # s; longest wait between two reconnection attempts

cluster:
  master: tcp://127.0.0.1:5550       # FRAME/SWAP publisher (the master binds here)
  ready: tcp://127.0.0.1:5551        # READY collector (the master binds here)
  frame_rate: 60
  barrier_timeout_ms: 200
  security: {curve: false, plaintext: false}  # curve: true needs master_key and wall_keys (`cave keys DIR`); without curve a master binding beyond loopback refuses to start unless plaintext: true
  # max_message_bytes: 1048576       # bytes; the largest message a socket accepts
  # readmit_frames: 10               # a dropped wall meets the barrier this many frames in a row
  # readmit_frames_max: 640          # that count doubles with each drop, up to this
  # swap_group: 0                    # GLX_NV_swap_group group the wall windows join (0 = none)
  # swap_barrier: 0                  # swap barrier that group binds to (0 = none; needs swap_group)

highlight:                           # Watanabe & Makino's emphasised highlight model
  threshold_omega: 6.283185307       # rad/s (2 pi): above it one eye loses the highlight
  switch_step: 0.2                   # s: the suppressed eye alternates every step
  darkening: auto                    # fraction 0..1, auto = the paper's Table 2, or {from_study: FILE} (cave study report)
  neighbour_rings: 1                 # edge-adjacency rings darkened around highlighted faces
  # sample_points: vertices+centroid # centroid | vertices | vertices+centroid | exact (any point of a face: docs/model.md) | grid:K (K 1..16)
  # classify: cpu                    # cpu: at sample_points | gpu: every visible fragment, display shader
  # coverage: visible                # gpu: visible = faces the eye sees | all = plus cpu pass at sample_points
  # omega_min_dt: 0.005              # s; shorter intervals are accumulated
  # hysteresis: 0.0                  # fraction of the threshold omega must fall below to stop
  # whole_steps: true                # switching lasts whole switch_steps
  # omega_tau: 0.0                   # s; exponential smoothing of omega, 0 = none
  # mode: switch                     # switch (the paper) | binocular | microdisparity | zero_disparity (docs/model.md)
  # microdisparity: 0.5              # mode microdisparity: fraction of the highlight's disparity kept

# app:                               # the application (cave.app; docs/app-tutorial.md)
#   name: ""                         # MODULE:CLASS or FILE.py:CLASS; "" = the built-in highlight viewer
#   options: {}                      # free-form JSON values handed to the application
#   max_payload_bytes: 65536         # bytes; largest application payload (state and events) per FRAME

# navigation:                        # the world in the CAVE and the wand's travel tools (docs/navigation.md)
  # mode: none                       # joystick travel: none | fly (axis 1 along the wand) | walk (floor plane, axis 0 turns)
  # speed: 1.0                       # m/s at full joystick deflection
  # turn_rate: 45.0                  # degrees/s; walk: turning at full deflection of axis 0
  # dead_zone: 0.1                   # joystick deflections up to this count as centred
  # grab_world_button: -1            # wand button 1..31 that makes the world follow the wand while held; -1 = off
  # scale_button: -1                 # wand button that scales the world about the wand tip (raise: bigger); -1 = off
  # reset_button: -1                 # wand button whose press puts the world back where it started; -1 = off
  # scale_rate: 2.0                  # 1/m; raising the tip 1 m multiplies the scale by e^scale_rate
  # scale_min: 0.01                  # the scale tool's bounds (CAVE metres per world unit)
  # scale_max: 100.0
  # translate: [0.0, 0.0, 0.0]       # m; initial transform: the world's origin in the CAVE frame
  # rotate_deg: [0.0, 0.0, 0.0]      # degrees; initial rotation of the world, R = Rz Ry Rx
  # scale: 1.0                       # initial scale (world -> CAVE = T(translate) R S(scale))

# viewers: []                       # extra viewers, drawn on request by `cave view --viewer NAME` (docs/viewers.md), e.g.
#   - {name: second, sensor: viewer2}                            # a second tracked head (tracking.sensors names viewer2)
#   - {name: audience, position: [0.0, 1.7, 1.4], rotate_deg: [-5.0, 0.0, 0.0]}   # a fixed audience head
#   each: name (unique; not head or main), sensor ("" = fixed head at position, rotate_deg degrees R = Rz Ry Rx),
#   eye_separation (m, 0.064 unless set) and head_to_eyes (m, [0.0, -0.08, -0.05] unless set)

render:
  near: 0.05                         # m
  far: 100.0                         # m, beyond near
  # msaa: null                       # samples: 0, 1, 2, 4, 8 or 16; unset: 4, but 0 on a software GL renderer (llvmpipe) under cave run and cave replay --render
  # overlay: false                   # the statistics overlay on every wall: frame number, fps, barrier wait, sample age, swap spread (cave run --overlay; a wall window's O key flips it)

scene:
  objects:
    - name: metal
      # Ten metal beads on a 1 m circle around the user, generated (builtin:torus, builtin:ring,
      # builtin:sphere and builtin:cube exist too, or give a path to any mesh file trimesh
      # reads): every wall shows some of them, each with its own emphasised highlight.
      mesh: builtin:beads
      position: [0.0, 1.3, -0.2]     # the circle's centre; grab it there with the wand
      rotate_deg: [0.0, 0.0, 0.0]
      scale: 1.0
      grab_radius: 0.3
      # material colours are linear RGB 0..1: diffuse, specular, ambient ([0, 0, 0] unless set);
      # shininess is the Phong exponent
      material: {diffuse: [0.7, 0.7, 0.7], specular: [1.0, 1.0, 1.0], shininess: 40}
  lights:
    - position: [0.0, 2.8, 0.5]
      intensity: [1.0, 1.0, 1.0]      # linear RGB; at most 8 lights
  # background: [0.05, 0.05, 0.08]   # linear RGB

# Each wall: its corners as seen from inside the CAVE, resolution in pixels, display headless |
# window, stereo quad_buffer | frame_sequential | side_by_side | mono, the host that drives it,
# and for display window the monitor (0 unless set) and window [x, y, width, height] (pixels;
# full screen on the monitor unless set).
# A wall shown by several projectors lists them under outputs (docs/projectors.md; examples in
# config/two_projectors.yaml and config/five_sided.yaml); each output has a name, a region
# [x0, y0, x1, y1] (fractions of the wall from its lower-left corner, overlaps allowed), and
# optionally a resolution, host (only the wall's own for now), monitor or window (a window of
# its own: full screen on that monitor, or at [x, y, w, h]; else a part of the wall's), a warp (four
# keystone corners or an MPCDI warp map .pfm), mirror (none | x | y | xy), blend (auto | none |
# a PNG), blend_exponent, black_level, gain, gamma and luminance ([peak, black] cd/m², measured by
# cave calibrate photometric). No outputs: one output covers the wall.
walls:
  - name: left
    corners: {lower_left: [-1.5, 0.0, 1.5], lower_right: [-1.5, 0.0, -1.5], upper_left: [-1.5, 2.4, 1.5]}
    resolution: [1400, 1120]
    display: headless
    stereo: quad_buffer
    host: render1
    # swap_eyes: false               # true: each eye's image goes where the other eye's would
    # crosstalk: [0.0, 0.0]          # leakage left into right, right into left (0..0.5), compensated
    # outputs: []                    # projector outputs; [] = one output covering the whole wall
    # surface: null                  # a curved screen: {cylinder: ...}, {sphere: ...} or {mesh: FILE} (docs/curved-screens.md)
  - name: front
    corners: {lower_left: [-1.5, 0.0, -1.5], lower_right: [1.5, 0.0, -1.5], upper_left: [-1.5, 2.4, -1.5]}
    resolution: [1400, 1120]
    display: headless
    stereo: quad_buffer
    host: render2
  - name: right
    corners: {lower_left: [1.5, 0.0, -1.5], lower_right: [1.5, 0.0, 1.5], upper_left: [1.5, 2.4, -1.5]}
    resolution: [1400, 1120]
    display: headless
    stereo: quad_buffer
    host: render3
