# The paper's three-cow scene (Watanabe & Makino, section 4): three metallic cows of diffuse
# reflectivity A 0.7, B 0.5 and C 0.3 (the paper's Table 2 cases), side by side in front of the
# user in the bundled three-wall CAVE. The paper showed them one at a time; side by side, one
# run compares the darkening that `highlight.darkening: auto` picks for each (Table 2: 11.3 %,
# 13.3 %, 16.7 % of the lightness of the neighbour faces).
#
# THE COW IS NOT INCLUDED. Put cow.obj here (next to this file) or change the three `mesh:`
# paths; a relative path is read relative to this file, an absolute one as it is. The cow the
# paper used has 5804 faces (2903 or 2904 vertices), is about 10.4 units long, head toward +x,
# up +y; `scale: 0.06` makes it 0.63 m long. Any closed, welded mesh works (docs/add-a-model.md).
#
#   cave check examples/three_cows.yaml
#   cave render --config examples/three_cows.yaml --out out/cows
#   cave run --config examples/three_cows.yaml --out out/cows-run
#
# Every key not given takes its default (docs/config-reference.md).
version: 1
units: m

viewer:
  eye_separation: 0.064              # m
  head_to_eyes: [0.0, -0.08, -0.05]  # eye midpoint in the head sensor's frame, m

tracking:
  source: replay                     # the bundled demo session (tracking.log left empty)
  sensors: {head: 1, wand: 2}
  wand_to_tip: [0.0, 0.0, -0.10]     # m

cluster:
  master: tcp://127.0.0.1:5550
  ready: tcp://127.0.0.1:5551
  frame_rate: 60                     # Hz
  barrier_timeout_ms: 200

highlight:                           # the paper's values
  threshold_omega: 6.283185307       # rad/s (2 pi): above it one eye loses the highlight
  switch_step: 0.2                   # s
  darkening: auto                    # per object from its diffuse reflectivity (Table 2)
  neighbour_rings: 1

scene:
  objects:
    - name: cow_a                    # A: diffuse reflectivity 0.7 (the paper's Figs. 6-11)
      mesh: cow.obj                  # put cow.obj here or change the path
      position: [-0.8, 1.2, -0.7]    # m, CAVE frame: the centre of the cow's bounding box
      rotate_deg: [0.0, 30.0, 0.0]   # turned a little toward the user
      scale: 0.06                    # cow units -> metres
      material: {diffuse: [0.7, 0.7, 0.7], specular: [1.0, 1.0, 1.0], shininess: 60}
    - name: cow_b                    # B: diffuse reflectivity 0.5
      mesh: cow.obj                  # put cow.obj here or change the path
      position: [0.0, 1.2, -0.7]
      rotate_deg: [0.0, 30.0, 0.0]
      scale: 0.06
      material: {diffuse: [0.5, 0.5, 0.5], specular: [1.0, 1.0, 1.0], shininess: 60}
    - name: cow_c                    # C: diffuse reflectivity 0.3
      mesh: cow.obj                  # put cow.obj here or change the path
      position: [0.8, 1.2, -0.7]
      rotate_deg: [0.0, 30.0, 0.0]
      scale: 0.06
      material: {diffuse: [0.3, 0.3, 0.3], specular: [1.0, 1.0, 1.0], shininess: 60}
  lights:
    - position: [0.0, 2.8, 0.5]      # m, above and behind the user
      intensity: [1.0, 1.0, 1.0]

# The bundled CAVE's walls (config/walls.yaml).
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
