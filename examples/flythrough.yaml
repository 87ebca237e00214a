# A scene you fly through (examples/flythrough.py, written on the cave.app API): a course of
# metal gates down the world's -z axis; each gate you fly through turns gold on every wall.
#
#   cave sim --config examples/flythrough.yaml      # on a desktop: arrow up flies, 2 grabs the world
#   cave run --config examples/flythrough.yaml      # the bundled demo log (it does not fly)
#   cave master / cave wall NAME --config examples/flythrough.yaml   # on the cluster
#
# Every key not given takes its default (docs/config-reference.md).
version: 1
units: m

viewer:
  eye_separation: 0.064              # m

tracking:
  source: replay                     # the bundled demo session (tracking.log left empty)
  sensors: {head: 1, wand: 2}
  wand_to_tip: [0.0, 0.0, -0.10]     # m

cluster:
  master: tcp://127.0.0.1:5550
  ready: tcp://127.0.0.1:5551
  frame_rate: 60                     # Hz
  barrier_timeout_ms: 200

navigation:                          # docs/navigation.md
  mode: fly                          # the joystick's axis 1 flies where the wand points
  speed: 2.0                         # m/s at full deflection
  grab_world_button: 1               # held: the world follows the wand
  reset_button: 3                    # press: back to the start

app:                                 # docs/app-tutorial.md
  name: flythrough.py:Flythrough     # read relative to this file
  options: {gates: 12, spacing: 2.5, start: 2.0, radius: 0.5, hud_wall: front}

scene:
  objects:
    - name: marker                   # a metal sphere at the start line (a walls.yaml object, in the world)
      mesh: builtin:sphere
      position: [0.0, 0.4, -1.0]
      scale: 0.15
      material: {diffuse: [0.7, 0.7, 0.7], specular: [1.0, 1.0, 1.0], shininess: 40}
  lights:
    - position: [0.0, 2.8, 0.5]
      intensity: [1.0, 1.0, 1.0]
  background: [0.02, 0.03, 0.06]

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
