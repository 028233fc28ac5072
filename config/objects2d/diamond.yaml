# Known object of thesis Figure 14 (one of the five D_S objects of Appendix D).
description: "the square turned 45 degrees: edge 20, diagonal sqrt(800) along the axes"
vertices:
  - [0, -14.142135623730951]
  - [14.142135623730951, 0]
  - [0, 14.142135623730951]
  - [-14.142135623730951, 0]
synthetic:
  rule: opposing
  pairs: [[0, 2], [1, 3]]
  edge_length: 20.0
  diagonal: 28.284271247461902
