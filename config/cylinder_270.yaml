# A 270-degree cylindrical screen of radius 3 m and 2.5 m high, open at the back, shown by four
# projectors, one wall (one render node) each: 67.5 degrees of arc apiece, meeting edge to edge.
# Angles: 0 = the front (-z), +90 = the right (+x); u runs from the range's start to its end
# (left to right as seen from inside), v from the bottom of the height range to its top
# (docs/curved-screens.md). `cave check --config config/cylinder_270.yaml` reports each wall's
# extent and its pixel size; `cave render --config config/cylinder_270.yaml --out DIR` draws them.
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

scene:
  objects:
    - name: metal
      mesh: builtin:beads
      position: [0.0, 1.3, -0.2]
      material: {diffuse: [0.7, 0.7, 0.7], specular: [1.0, 1.0, 1.0], shininess: 40}
  lights:
    - position: [0.0, 2.8, 0.5]

walls:
  - name: cyl_left
    surface:
      cylinder: {radius: 3.0, angle_range_deg: [-135.0, -67.5], height_range: [0.0, 2.5]}
    resolution: [1280, 906]           # 2.76 mm pixels along the arc and up
    host: render1
  - name: cyl_front_left
    surface:
      cylinder: {radius: 3.0, angle_range_deg: [-67.5, 0.0], height_range: [0.0, 2.5]}
    resolution: [1280, 906]
    host: render2
  - name: cyl_front_right
    surface:
      cylinder: {radius: 3.0, angle_range_deg: [0.0, 67.5], height_range: [0.0, 2.5]}
    resolution: [1280, 906]
    host: render3
  - name: cyl_right
    surface:
      cylinder:
        radius: 3.0
        angle_range_deg: [67.5, 135.0]
        height_range: [0.0, 2.5]
        axis_point: [0.0, 0.0, 0.0]   # the defaults: the axis is the CAVE's vertical through the origin
        axis_dir: [0.0, 1.0, 0.0]
    resolution: [1280, 906]
    host: render4
