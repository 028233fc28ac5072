# Known object of thesis Figure 14 (coordinates not printed in the thesis: designed here).
description: "power drill: 24 x 8 body with a chuck on the right, a 6-wide grip below it, a battery foot"
vertices: [[-11, -16], [1, -16], [1, -12], [-2, -12], [-2, 4], [10, 4], [10, 6.5], [16, 6.5],
           [16, 9.5], [10, 9.5], [10, 12], [-14, 12], [-14, 4], [-8, 4], [-8, -12], [-11, -12]]
