"""2D grasps of thesis chapter 4: objects, contact points, the eight grasping features, labels.

Modules: :mod:`.objects` (the 13 known polygons, validation), :mod:`.silhouettes` (unknown objects
from binary images), :mod:`.contacts` (100 contacts by arc length), :mod:`.features` (§4.4),
:mod:`.labels` (Appendix D's D_S and user label files), :mod:`.figures`, :mod:`.stage` (the feature
table) and :mod:`.cli` (``icrcage features``). Importing the package imports none of them.
"""
