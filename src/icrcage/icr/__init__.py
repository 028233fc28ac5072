"""Independent Contact Regions (thesis §3.2, Appendices A-C) on any contact elements.

The engine sees only extreme points, normals and an adjacency graph (:mod:`.elements`), so the same
code serves triangle meshes, 2D contact points on a polygon's boundary and oriented point clouds.
Numba kernels are compiled (or loaded from cache) on first use, not at import.
"""

from .elements import Elements, from_contacts, from_mesh, from_point_cloud
from .engine import BACKENDS, ICRResult, quality, run_icr
from .regions import adjacency_ball, icr_regions, stable_set

__all__ = [
    "BACKENDS", "Elements", "ICRResult", "adjacency_ball", "from_contacts", "from_mesh",
    "from_point_cloud", "icr_regions", "quality", "run_icr", "stable_set",
]
