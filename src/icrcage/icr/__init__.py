"""Independent Contact Regions (thesis §3.2, Appendices A-C) on any contact elements.

The engine sees only extreme points, normals and an adjacency graph (:mod:`.elements`), so the same
code serves triangle meshes, 2D contact points on a polygon's boundary and oriented point clouds.
Numba kernels are compiled (or loaded from cache) on first use, not at import.

Importing this package is cheap (:mod:`.settings`, the config schema, needs no numpy); the names
below load their module on first use.
"""

from __future__ import annotations

from icrcage.lazy import exports

_EXPORTS = {
    "Elements": "elements",
    "from_contacts": "elements",
    "from_mesh": "elements",
    "from_point_cloud": "elements",
    "BACKENDS": "engine",
    "ICRResult": "engine",
    "quality": "engine",
    "run_icr": "engine",
    "adjacency_ball": "regions",
    "icr_regions": "regions",
    "stable_set": "regions",
}

__all__, __getattr__, __dir__ = exports(__name__, _EXPORTS, globals())
