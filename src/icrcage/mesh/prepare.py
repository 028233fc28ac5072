"""The mesh stage: from an object's source to ``<out_dir>/<name>.ply`` and ``<name>.json``.

Per object: load (or generate, or reconstruct) -> clean -> orient outward -> remesh to the
target count (not the generated spheres) -> clean again -> measure -> write. The PLY holds float64
coordinates; the json holds the measurements (``quality.mesh_stats``), what was repaired, where
the object came from and how long each step took. Both files appear at the end, complete, or
not at all.
"""

from __future__ import annotations

import json
import logging
import os
import platform
import time
from pathlib import Path

from icrcage.errors import UserError
from icrcage.outputs import output_set

__all__ = ["prepare_object", "run_mesh_stage"]

log = logging.getLogger("icrcage.mesh")


def _option(mesh_cfg: dict, key: str):
    from icrcage.mesh.sources import option

    value = option(mesh_cfg, key)
    return option(None, key) if value is None else value


def _number(mesh_cfg: dict, key: str, kind=float, low=None):
    value = _option(mesh_cfg, key)
    try:
        if isinstance(value, bool):
            raise TypeError
        number = kind(value)
        if kind is int and number != value:
            raise ValueError
    except (TypeError, ValueError):
        raise UserError(f"mesh.{key}: expected {kind.__name__}, got {value!r}") from None
    if low is not None and number < low:
        raise UserError(f"mesh.{key}: must be >= {low}, got {value!r}")
    return number


def _source_label(name: str, source: dict) -> str:
    return source.get("path") or name


def prepare_object(name: str, mesh_cfg: dict, out_dir: str | os.PathLike) -> dict:
    """Prepare one object and write ``out_dir/<name>.ply`` and ``out_dir/<name>.json``.

    Parameters
    ----------
    name : str
      An object of ``object_names(mesh_cfg)``.
    mesh_cfg : dict
      The ``mesh`` config section; missing keys take their values in ``config/mesh/default.yaml``.
    out_dir : path
      Created if needed.

    Returns
    -------
    dict
      What the json holds: ``object``, ``source``, the ``quality.mesh_stats`` keys
      (``triangles``, ``vertices``, ``watertight``, ``edge_ratio``, ``area``, ``bbox``, ...),
      ``input`` (triangles and vertices as loaded), ``repairs`` (counts, see
      ``clean.clean_mesh``), ``remesh`` (None when not remeshed), ``post_remesh_repairs``,
      ``warnings``, ``timing_s``, ``versions``.

    Raises
    ------
    UserError
      ``"<file>: <reason>"`` for an unusable input or config value; nothing is written then.
    """
    import numpy as np

    from icrcage.mesh import clean, io, quality, remesh, sources

    t_start = time.perf_counter()
    timing: dict[str, float] = {}
    warnings: list[str] = []
    out_dir = Path(out_dir)

    spec = sources.object_spec(name, mesh_cfg)
    target = int(spec.get("target_faces") or _number(mesh_cfg, "target_faces", int, 4))
    merge_tol = _number(mesh_cfg, "merge_tolerance", float, 0.0)
    min_fraction = _number(mesh_cfg, "min_component_fraction", float, 0.0)

    log.info("%s: loading (%s)", name, spec["source"])
    t = time.perf_counter()
    vertices, faces, source = sources.load_source(name, spec, mesh_cfg)
    timing["load"] = time.perf_counter() - t
    where = _source_label(name, source)
    loaded = {"triangles": int(len(faces)), "vertices": int(len(vertices))}
    log.info("%s: loaded %d vertices, %d triangles (%.2f s)", name, len(vertices), len(faces),
             timing["load"])

    # progress lines before the slow steps: a large scan spends minutes in each
    log.info("%s: cleaning %d triangles", name, len(faces))
    t = time.perf_counter()
    vertices, faces, repairs = clean.clean_mesh(
        vertices, faces, merge_tolerance=merge_tol, min_component_fraction=min_fraction,
        label=name)
    timing["clean"] = time.perf_counter() - t
    if len(faces) == 0:
        raise UserError(f"{where}: no triangles left after cleaning")

    remesh_info, post_repairs = None, None
    if spec.get("remesh", True):
        log.info("%s: remeshing %d triangles to about %d (cleaned in %.2f s)", name, len(faces),
                 target, timing["clean"])
        t = time.perf_counter()
        vertices, faces, remesh_info = remesh.isotropic_remesh(
            vertices, faces, target,
            tolerance=_number(mesh_cfg, "count_tolerance", float, 0.0),
            max_passes=_number(mesh_cfg, "remesh_passes", int, 1),
            iterations=_number(mesh_cfg, "remesh_iterations", int, 1),
            feature_angle=_number(mesh_cfg, "feature_angle", float, 0.0),
            label=name)
        if not remesh_info["within_tolerance"]:
            warnings.append(f"remeshing got {len(faces)} triangles for a target of {target}")
        # the remesher can leave the odd fin or sliver; the same repairs, counted apart
        vertices, faces, post_repairs = clean.clean_mesh(
            vertices, faces, merge_tolerance=0.0, min_component_fraction=min_fraction,
            label=name)
        timing["remesh"] = time.perf_counter() - t
        if len(faces) == 0:
            raise UserError(f"{where}: remeshing left no triangles")

    log.info("%s: measuring %d triangles", name, len(faces))
    t = time.perf_counter()
    stats = quality.mesh_stats(vertices, faces)
    if not stats["watertight"]:
        msg = (f"mesh is open or not manifold ({stats['boundary_edges']} boundary edges, "
               f"{stats['nonmanifold_edges']} non-manifold edges); going on")
        warnings.append(msg)
        log.warning("%s: %s", where, msg)
    timing["measure"] = time.perf_counter() - t

    import trimesh

    versions = {"python": platform.python_version(), "numpy": np.__version__,
                "trimesh": trimesh.__version__}
    if remesh_info is not None:
        import pymeshlab

        versions["pymeshlab"] = getattr(pymeshlab, "__version__", None) or _dist_version(
            "pymeshlab")
    if spec["source"] == "cloud":
        import open3d

        versions["open3d"] = open3d.__version__

    timing["total"] = time.perf_counter() - t_start
    result = {
        "object": name,
        "source": source,
        **stats,
        "input": loaded,
        "repairs": repairs,
        "remesh": remesh_info,
        "post_remesh_repairs": post_repairs,
        "warnings": warnings,
        "timing_s": timing,
        "versions": versions,
    }

    t = time.perf_counter()
    ply = io.ply_bytes(vertices, faces, comment=f"icrcage mesh {name}")
    text = json.dumps(result, indent=2) + "\n"
    # one set, the PLY (what the ICR jobs read) its marker
    with output_set():
        io.atomic_write(out_dir / f"{name}.json", text)
        io.atomic_write(out_dir / f"{name}.ply", ply)
    log.info("%s: wrote %s (%d vertices, %d triangles, watertight %s; %.2f s)", name,
             out_dir / f"{name}.ply", len(vertices), len(faces), stats["watertight"],
             time.perf_counter() - t_start)
    return result


def _dist_version(dist: str):
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(dist)
    except PackageNotFoundError:
        return None


def run_mesh_stage(mesh_cfg: dict, out_dir: str | os.PathLike,
                   objects: list[str] | None = None) -> tuple[dict[str, dict], dict[str, UserError]]:
    """Prepare several objects; one object's bad input does not stop the others.

    Parameters
    ----------
    mesh_cfg : dict
      The ``mesh`` config section.
    out_dir : path
    objects : list of str, optional
      Names to prepare; default every object of ``object_names(mesh_cfg)``.

    Returns
    -------
    done : dict
      name -> what ``prepare_object`` returned.
    failed : dict
      name -> the ``UserError`` that stopped it (its message is ``"<file>: <reason>"``).

    Raises
    ------
    UserError
      When the config itself is bad or names an unknown object.
    """
    from icrcage.mesh.sources import object_names

    names = object_names(mesh_cfg)
    if objects is None:
        objects = names
    unknown = [o for o in objects if o not in names]
    if unknown:
        raise UserError(f"unknown object {unknown[0]!r} (known: {', '.join(names) or 'none'})")
    done, failed = {}, {}
    for k, name in enumerate(objects, 1):
        log.info("[%d/%d] %s", k, len(objects), name)
        try:
            done[name] = prepare_object(name, mesh_cfg, out_dir)
        except UserError as exc:
            failed[name] = exc
    return done, failed
