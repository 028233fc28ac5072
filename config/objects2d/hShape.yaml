# Known object of thesis Figure 14 (coordinates not printed in the thesis: designed here).
description: "letter H, 30 x 30: two 8-wide posts joined by a 6-high crossbar"
vertices: [[-15, -15], [-7, -15], [-7, -3], [7, -3], [7, -15], [15, -15],
           [15, 15], [7, 15], [7, 3], [-7, 3], [-7, 15], [-15, 15]]
