# Known object of thesis Figure 14 (coordinates not printed in the thesis: designed here).
description: "bottle: 12 x 20 body, shoulders tapering to a 4-wide, 6-high neck"
vertices: [[-6, -15], [6, -15], [6, 5], [2, 9], [2, 15], [-2, 15], [-2, 9], [-6, 5]]
