# A five-sided CAVE: front, left and right walls (3 m x 2.4 m), a 3 m x 3 m floor and a
# 3 m x 3 m ceiling, every edge a seam at right angles. The floor is seen from inside looking
# down with the front wall at its top edge; the ceiling looking up with the front wall at its
# bottom edge (corners as seen from inside, so every normal points into the CAVE).
# `cave check config/five_sided.yaml` lists its 8 seams; `cave render --config ... --out DIR`
# draws all five and the unfolded preview (ceiling above, floor below the front wall).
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
    - position: [0.0, 2.3, 0.5]

walls:
  - name: left
    corners: {lower_left: [-1.5, 0.0, 1.5], lower_right: [-1.5, 0.0, -1.5], upper_left: [-1.5, 2.4, 1.5]}
    resolution: [1400, 1120]
    host: render1
  - name: front
    corners: {lower_left: [-1.5, 0.0, -1.5], lower_right: [1.5, 0.0, -1.5], upper_left: [-1.5, 2.4, -1.5]}
    resolution: [1400, 1120]
    host: render2
  - name: right
    corners: {lower_left: [1.5, 0.0, -1.5], lower_right: [1.5, 0.0, 1.5], upper_left: [1.5, 2.4, -1.5]}
    resolution: [1400, 1120]
    host: render3
  - name: floor
    corners: {lower_left: [-1.5, 0.0, 1.5], lower_right: [1.5, 0.0, 1.5], upper_left: [-1.5, 0.0, -1.5]}
    resolution: [1400, 1400]
    host: render4
  - name: ceiling
    corners: {lower_left: [-1.5, 2.4, -1.5], lower_right: [1.5, 2.4, -1.5], upper_left: [-1.5, 2.4, 1.5]}
    resolution: [1400, 1400]
    host: render5
