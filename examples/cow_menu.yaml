# The paper's three cows with a wand menu that changes the neighbour darkening (examples/cow_menu.py,
# written on the cave.app API): wand button 1 / 2 (keys 2 / 3 in cave sim), or the joystick pushed
# right / left, steps through the levels; the menu is drawn on the front wall.
#
# THE COW IS NOT INCLUDED: put cow.obj next to this file or change the three `mesh:` paths (see
# examples/three_cows.yaml, whose scene this is).
#
#   cave sim --config examples/cow_menu.yaml
#   cave run --config examples/cow_menu.yaml
#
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

app:                                 # docs/app-tutorial.md
  name: cow_menu.py:CowMenu          # read relative to this file
  options: {levels: [auto, 0.0, 0.1, 0.2, 0.3, 0.5], menu_wall: front}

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
