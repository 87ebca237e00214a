# A three-wall CAVE whose front wall is shown by two overlapping, keystoned projectors
# (docs/projectors.md). Each projector covers 60 % of the wall's width; they overlap in the
# middle 20 % (0.6 m), where auto blend ramps their light down linearly so the sum is the light
# of one. Each is tilted a little off the screen's axis: its four keystone corners are where its
# image's corners must be drawn in its own framebuffer (fractions, lower-left origin) so that they
# land on the corners of its region, as measured with `cave pattern` grids. The right projector
# is a little brighter and bluer than the left: its gain and gamma bring it down to match.
# Coordinates: CAVE frame, metres, +y up, origin on the floor at the centre, front toward -z.
version: 1
units: m

viewer:
  eye_separation: 0.064
  head_to_eyes: [0.0, -0.08, -0.05]

tracking:
  source: replay
  log: demo_tracklog.jsonl
  sensors: {head: 1, wand: 2}
  wand_to_tip: [0.0, 0.0, -0.10]

cluster:
  master: tcp://127.0.0.1:5550
  ready: tcp://127.0.0.1:5551

highlight:
  darkening: auto

render:
  near: 0.05
  far: 100.0
  msaa: 4

scene:
  objects:
    - name: metal
      mesh: builtin:beads
      position: [0.0, 1.3, -0.2]
      material: {diffuse: [0.7, 0.7, 0.7], specular: [1.0, 1.0, 1.0], shininess: 40}
  lights:
    - position: [0.0, 2.8, 0.5]

walls:
  - name: left
    corners: {lower_left: [-1.5, 0.0, 1.5], lower_right: [-1.5, 0.0, -1.5], upper_left: [-1.5, 2.4, 1.5]}
    resolution: [1400, 1120]
    host: render1
  - name: front
    corners: {lower_left: [-1.5, 0.0, -1.5], lower_right: [1.5, 0.0, -1.5], upper_left: [-1.5, 2.4, -1.5]}
    resolution: [1400, 1120]          # the wall as one image (cave render); each projector renders its own size
    host: render2
    outputs:
      - name: front_a                 # the left projector: 1.8 m of the wall, from its left edge
        region: [0.0, 0.0, 0.6, 1.0]
        resolution: [1280, 1024]
        warp: [[0.02, 0.01], [0.99, 0.03], [0.97, 0.99], [0.0, 0.96]]
        blend: auto
        black_level: 0.004            # lifts the single-covered part to the overlap's double black
      - name: front_b                 # the right projector, rear-projected (mirrored in x)
        region: [0.4, 0.0, 1.0, 1.0]
        resolution: [1280, 1024]
        warp: [[0.01, 0.03], [0.98, 0.0], [1.0, 0.97], [0.03, 0.99]]
        mirror: x
        blend: auto
        blend_exponent: 1.0
        black_level: 0.004
        gain: [0.94, 0.95, 0.90]
        gamma: 2.3
  - name: right
    corners: {lower_left: [1.5, 0.0, -1.5], lower_right: [1.5, 0.0, 1.5], upper_left: [1.5, 2.4, -1.5]}
    resolution: [1400, 1120]
    host: render3
