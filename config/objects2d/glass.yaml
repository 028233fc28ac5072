# Known object of thesis Figure 14 (coordinates not printed in the thesis: designed here).
description: "wine glass: 14-wide foot, 2-wide stem 11 high, bowl flaring from 14 to 16 wide"
vertices: [[-7, -15], [7, -15], [7, -13], [1, -11], [1, 0], [7, 3], [8, 15], [-8, 15], [-7, 3],
           [-1, 0], [-1, -11], [-7, -13]]
