# Known object of thesis Figure 14 (one of the five D_S objects of Appendix D).
description: "square, edge 20, axis-aligned, centred at the origin"
vertices: [[-10, -10], [10, -10], [10, 10], [-10, 10]]
synthetic:
  rule: opposing            # Appendix D: contacts on opposing edges; distance + centre score
  pairs: [[0, 2], [1, 3]]   # edge k runs from vertex k to vertex k+1
  edge_length: 20.0         # L_e
  diagonal: 28.284271247461902  # L_d = sqrt(800)
