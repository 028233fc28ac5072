# Known object of thesis Figure 14 (one of the five D_S objects; coordinates not printed: designed).
description: "the 20 x 20 square with small V notches (depth 4, opening 8) in its left and right sides, about the x axis"
vertices: [[-10, -10], [10, -10], [10, -4], [6, 0], [10, 4], [10, 10], [-10, 10], [-10, 4],
           [-6, 0], [-10, -4]]
synthetic:
  rule: concave             # Appendix D: opposing parallel edges (square rule) + opposing notches
  axis: x                   # main axis: d_s is a contact's distance to it
  pairs: [[0, 5]]           # bottom and top edges, scored like the square
  edge_length: 20.0
  diagonal: 28.284271247461902
  notches: [[2, 3], [7, 8]] # right notch, left notch (two edges each)
  notch_length: 4.0         # L_e of the notch formula: the notch's half-opening, the largest |d_s|
