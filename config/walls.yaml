# A three-wall CAVE like the paper's ChuoCAVE: front, left and right walls, 3 m x 2.4 m each,
# meeting at right angles, stereo on every wall. Coordinates: CAVE frame, metres, +y up,
# origin on the floor at the centre, the user faces the front wall (toward -z).
# Every process (cave run, cave master, cave wall NAME, cave track) reads this same file.
version: 1
units: m

viewer:
  eye_separation: 0.064              # m
  head_to_eyes: [0.0, -0.08, -0.05]  # eye midpoint in the head sensor's frame, m

tracking:
  source: replay                     # replay | fastrak | isense | flock | dtrack | vrpn | server
  log: demo_tracklog.jsonl           # the bundled recorded session (relative to this file)
  port: /dev/ttyUSB0                 # any pyserial URL: /dev/..., loop://, socket://host:port
  baudrate: 115200
  format: binary                     # FASTRAK / IS-900 output format: ascii | binary
  sensors: {head: 1, wand: 2}        # station number of each role
  tracker_to_cave: {translate: [0, 0, 0], rotate_deg: [0, 0, 0], scale: 1.0}
  wand_to_tip: [0.0, 0.0, -0.10]     # wand tip in the wand sensor's frame, m
  filter: {kind: none}               # none | one_euro (min_cutoff Hz, beta, d_cutoff Hz)

cluster:
  master: tcp://127.0.0.1:5550       # FRAME/SWAP publisher (the master binds here)
  ready: tcp://127.0.0.1:5551        # READY collector (the master binds here)
  frame_rate: 60
  barrier_timeout_ms: 200
  security: {curve: false}

highlight:                           # Watanabe & Makino's emphasised highlight model
  threshold_omega: 6.283185307       # rad/s (2 pi): above it one eye loses the highlight
  switch_step: 0.2                   # s: the suppressed eye alternates every step
  darkening: auto                    # fraction 0..1, or auto = from the paper's Table 2
  neighbour_rings: 1                 # edge-adjacency rings darkened around highlighted faces

render:
  near: 0.05
  far: 100.0
  msaa: 4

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
      material: {diffuse: [0.7, 0.7, 0.7], specular: [1.0, 1.0, 1.0], shininess: 40}
  lights:
    - position: [0.0, 2.8, 0.5]
      intensity: [1.0, 1.0, 1.0]

walls:
  - name: left
    corners: {lower_left: [-1.5, 0.0, 1.5], lower_right: [-1.5, 0.0, -1.5], upper_left: [-1.5, 2.4, 1.5]}
    resolution: [1400, 1120]
    display: headless
    stereo: quad_buffer
    host: render1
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
