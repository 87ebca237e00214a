# The paper's second questionnaire (Watanabe & Makino §3.3, Table 3) as a `cave study`.
#
# The participant first watches the cow rendered conventionally (no darkening, no switching),
# then with the proposed emphasis (darkening from Table 2, switching at 2 pi rad/s), and scores
# three statements from 7 (definitely yes) to 1 (definitely no) against the conventional one.
# `cave study report` gives the score histograms (Table 3 layout), their means and the
# correlations between the questions (the paper quotes 0.854 for a-b, 0.602 for b-c and
# 0.329 for a-c).
#
# THE COW IS NOT INCLUDED: put cow.obj next to this file or change the mesh path.
#
#   cave study run examples/study_table3.yaml --participant P01
#   cave study report study_out/results.jsonl
kind: cave study
version: 1
name: table3
duration_s: 60                 # s; the paper's examinees manipulated the cow freely
repetitions: 1
order: fixed                   # conventional first, as the paper
objects:
  cow: {mesh: cow.obj, scale: 0.06, position: [0.0, 1.2, -0.6], diffuse: [0.7, 0.7, 0.7], specular: [1, 1, 1], shininess: 60}
conditions:
  - {label: conventional, object: cow, darkening: 0.0, switching: false}
  - {label: proposed, object: cow, darkening: auto, switching: true, threshold_omega: 6.283185307}
questions:
  - id: a
    text: (a) Do you feel the highlight more brightly?
    scale: 1-7
    when: {switching: [true]}   # asked after the proposed rendering, compared with the conventional
  - id: b
    text: (b) Do you feel the metallic object more metallicly?
    scale: 1-7
    when: {switching: [true]}
  - id: c
    text: (c) Do you feel the highlight realistic when the images with/without highlight switch?
    scale: 1-7
    when: {switching: [true]}
