# Known object of thesis Figure 14 (one of the five D_S objects of Appendix D).
description: "regular 16-gon, circumradius 10, centred at the origin, vertex 0 on +x"
regular: {sides: 16, circumradius: 10.0, phase_deg: 0.0}
synthetic:
  rule: circle              # Appendix D: normals more than 90 degrees apart; angle + edge-position score
