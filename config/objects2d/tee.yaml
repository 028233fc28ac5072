# Not a thesis object: the README's example of a user's own polygon (add its name to features.known).
description: "letter T, 24 x 24: a 24 x 6 bar on a 6-wide stem"
vertices: [[-3, -12], [3, -12], [3, 6], [12, 6], [12, 12], [-12, 12], [-12, 6], [-3, 6]]
