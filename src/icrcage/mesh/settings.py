"""The ``mesh`` section of the config (``config/mesh/default.yaml``): its schema.

:class:`MeshSettings` gives the section's types and ranges; each object's spec (``objects``) is
checked by :func:`icrcage.mesh.sources.check_spec`, the one place that knows the sources and their
keys. The values stay in the YAML. Cheap to import (pydantic, stdlib).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field, field_validator

from icrcage.names import check_object_name
from icrcage.schema import Section

Count = Annotated[int, Field(ge=1)]
NonNegative = Annotated[float, Field(ge=0)]
#: a folder or file list: a list of paths, one path, or null (none)
Paths = list[str] | str | None


class MeshCloud(Section):
    """``mesh.cloud``: how oriented point clouds become surfaces (``mesh.reconstruct``)."""

    method: Literal["poisson", "ball_pivoting"]
    depth: Count
    density_quantile: Annotated[float, Field(ge=0, lt=1)]
    radii: list[Annotated[float, Field(gt=0)]] | None


class MeshSettings(Section):
    """``mesh``: the objects and how every remeshed one is made."""

    target_faces: Annotated[int, Field(ge=4)]
    count_tolerance: NonNegative
    remesh_passes: Count
    remesh_iterations: Count
    feature_angle: NonNegative
    merge_tolerance: NonNegative
    min_component_fraction: Annotated[float, Field(ge=0, lt=1)]
    objects: dict[str, dict[str, Any] | None] | None
    folders: Paths
    clouds: Paths
    cloud: MeshCloud
    out_dir: Annotated[str, Field(min_length=1)]

    @field_validator("objects")
    @classmethod
    def _specs(cls, objects: dict | None) -> dict | None:
        """Each spec as the mesh stage reads it (a UserError names the object and key)."""
        from icrcage.mesh.sources import check_spec

        for name, spec in (objects or {}).items():
            check_object_name(name, f"mesh.objects.{name}")
            if spec is not None:
                check_spec(name, spec)
        return objects
