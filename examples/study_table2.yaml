# The paper's first questionnaire (Watanabe & Makino §3.3, Table 2) as a `cave study`.
#
# Three metallic cows of diffuse reflectivity A 0.7, B 0.5 and C 0.3 are shown one at a time,
# each with its neighbour faces darkened by 5 … 30 % of their HLS lightness; after each showing
# the participant answers two yes/no questions. `cave study report` counts, per cow and per
# question, the participants whose *first* yes (the lowest level answered yes) is at each level:
# the layout of Table 2; its "emphasized" means become the darkening table
# (`highlight.darkening: {from_study: darkening.yaml}`), as the paper's 11.33 / 13.33 / 16.67 %.
#
# THE COW IS NOT INCLUDED: put cow.obj next to this file or change the three mesh paths (a
# relative path is read relative to this file). The paper's cow has 5804 faces; scale 0.06
# makes it about 0.63 m long.
#
#   cave study run examples/study_table2.yaml --participant P01
#   cave study report study_out/results.jsonl --out study_out/report
kind: cave study
version: 1
name: table2
duration_s: 20                 # s each condition is shown
repetitions: 1
order: fixed                   # as the paper: cow by cow, 5 % up to 30 % (random | latin_square)
seed: 1                        # for order: random (shuffled per participant from seed and id)
objects:
  A: {mesh: cow.obj, scale: 0.06, position: [0.0, 1.2, -0.6], diffuse: [0.7, 0.7, 0.7], specular: [1, 1, 1], shininess: 60}
  B: {mesh: cow.obj, scale: 0.06, position: [0.0, 1.2, -0.6], diffuse: [0.5, 0.5, 0.5], specular: [1, 1, 1], shininess: 60}
  C: {mesh: cow.obj, scale: 0.06, position: [0.0, 1.2, -0.6], diffuse: [0.3, 0.3, 0.3], specular: [1, 1, 1], shininess: 60}
conditions:                    # every combination: A-d5, A-d10, …, C-d30
  object: [A, B, C]
  darkening: [0.05, 0.10, 0.15, 0.20, 0.25, 0.30]
  switching: [true]            # the paper's switching at 2 pi rad/s stays on
  threshold_omega: [6.283185307]
questions:
  - id: unnatural
    text: Do you feel the boundary line unnatural?
    scale: yes_no
  - id: emphasized
    text: Do you feel the highlight emphasized?
    scale: yes_no
report:
  darkening_from: emphasized   # the darkening table is the mean first-yes level of this question
