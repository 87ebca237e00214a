# The front half of a dome: a hemisphere of radius 3 m centred on the floor at the CAVE's origin,
# azimuth -90..90 degrees (left to right through the front, -z), elevation 0..90 (the horizon up
# to the zenith). One wall shown by two projectors that overlap by 10 % of the azimuth, blended.
# u runs along the azimuth, v along the elevation (docs/curved-screens.md); the top row of each
# output is the zenith, where the pixels shrink to a point.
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
  - name: dome
    surface:
      sphere: {radius: 3.0, azimuth_range_deg: [-90.0, 90.0], elevation_range_deg: [0.0, 90.0], centre: [0.0, 0.0, 0.0]}
    resolution: [1600, 800]           # the whole dome as one image (cave render); each projector renders its own
    outputs:
      - name: dome_left
        region: [0.0, 0.0, 0.55, 1.0]
        resolution: [880, 800]
        blend: auto
      - name: dome_right
        region: [0.45, 0.0, 1.0, 1.0]
        resolution: [880, 800]
        blend: auto
