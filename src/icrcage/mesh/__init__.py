"""The mesh stage: test objects as clean, outward-wound, evenly triangulated float64 meshes.

Modules:

``settings``     the ``mesh`` config section's schema
``sources``      which objects the config names and where their triangles come from
``primitives``   Blender-style ico-spheres, the box
``io``           ``load_mesh`` for any mesh file, float64 PLY writing, atomic writes
``clean``        merging, dropping bad faces and pieces, outward winding
``remesh``       isotropic remeshing to a triangle count (pymeshlab)
``reconstruct``  surfaces from oriented point clouds (Open3D)
``quality``      the numbers in ``<object>.json``
``prepare``      one object from source to files; the whole stage
``cli``          ``icrcage mesh ...``

Importing this package is cheap; the names below load their module on first use.
"""

from __future__ import annotations

from icrcage.lazy import exports

_EXPORTS = {
    "object_names": "sources",
    "object_specs": "sources",
    "YCB_FILES": "sources",
    "ico_sphere": "primitives",
    "load_mesh": "io",
    "write_ply": "io",
    "clean_mesh": "clean",
    "isotropic_remesh": "remesh",
    "reconstruct_surface": "reconstruct",
    "mesh_stats": "quality",
    "prepare_object": "prepare",
    "run_mesh_stage": "prepare",
}

__all__, __getattr__, __dir__ = exports(__name__, _EXPORTS, globals())
