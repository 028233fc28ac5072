# Known object of thesis Figure 14 (coordinates not printed in the thesis: designed here).
description: "U shape: a 24 x 20 block with an 8-wide, 10-deep slot cut from the top"
vertices: [[-12, -10], [12, -10], [12, 10], [4, 10], [4, 0], [-4, 0], [-4, 10], [-12, 10]]
