# Known object of thesis Figure 14 (one of the five D_S objects; coordinates not printed: designed).
description: "hConcaveSmall turned 90 degrees: small V notches in the top and bottom sides, about the y axis"
vertices: [[10, -10], [10, 10], [4, 10], [0, 6], [-4, 10], [-10, 10], [-10, -10], [-4, -10],
           [0, -6], [4, -10]]
synthetic:
  rule: concave
  axis: y
  pairs: [[0, 5]]           # right and left edges
  edge_length: 20.0
  diagonal: 28.284271247461902
  notches: [[2, 3], [7, 8]] # top notch, bottom notch
  notch_length: 4.0
