# Known object of thesis Figure 14 (coordinates not printed in the thesis: designed here).
description: "letter S, 24 x 30, bars 6 thick: three horizontal bars joined left-top and right-bottom"
vertices: [[-12, -15], [12, -15], [12, 3], [-6, 3], [-6, 9], [12, 9],
           [12, 15], [-12, 15], [-12, -3], [6, -3], [6, -9], [-12, -9]]
