# Known object of thesis Figure 14 (coordinates not printed in the thesis: designed here).
description: "30 x 20 block with deep trapezoid notches (depth 8) in its left and right sides, on the x axis"
vertices: [[-15, -10], [15, -10], [15, -5], [7, -2], [7, 2], [15, 5], [15, 10], [-15, 10],
           [-15, 5], [-7, 2], [-7, -2], [-15, -5]]
