"""2D grasp objects: simple polygons, validated, counter-clockwise (thesis §4.2, Figure 14).

An object of the feature stage is a simple polygon (no self-intersection) given by its vertices.
The 13 known objects of Figure 14 are data in the config tree, one YAML file each in
``config/objects2d/<name>.yaml``::

    description: "square, edge 20, axis-aligned, centred at the origin"
    vertices: [[-10, -10], [10, -10], [10, 10], [-10, 10]]     # or
    regular: {sides: 16, circumradius: 10.0, phase_deg: 0.0}   # a regular polygon
    rotate_deg: 0.0                                            # optional, about the origin
    synthetic: {rule: opposing, ...}                           # optional: Appendix D (labels.py)

Unknown objects come from silhouette images (:mod:`.silhouettes`). Every polygon, from either
source, passes :func:`check_polygon`: repeated vertices are dropped, fewer than 3 distinct vertices,
zero area or self-intersection is a :class:`~icrcage.errors.UserError` naming the object, and the
vertex order is made counter-clockwise (so that the right-hand side of each edge is outward).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from icrcage.errors import UserError

#: The 13 known objects of thesis Figure 14, in the thesis's order of §4.5.3.
KNOWN_OBJECTS = (
    "circle", "square", "diamond", "hShape", "ring", "sShape", "bottle", "driller", "glass",
    "hConcave", "hConcaveSmall", "simpleConcave", "vConcaveSmall",
)

KINDS = ("known", "unknown")


@dataclass(frozen=True)
class Object2D:
    """One 2D object of the feature table.

    Attributes
    ----------
    name : str
      Unique name (the YAML file stem, or the silhouette's file stem).
    kind : {"known", "unknown"}
      Known objects carry labels (Figure 14); unknown ones are silhouettes (Figure 15).
    vertices : (v, 2) float64
      Counter-clockwise vertices, no repeated vertex, not closed (the last is not the first).
    source : str
      Where the polygon came from (a YAML file, an image, ``skimage.data.horse``).
    description : str
      One line saying what the shape is.
    synthetic : dict or None
      The Appendix D heuristic of this object (see :mod:`.labels`), None when it has none.
    extra : dict
      Source-specific facts (silhouettes: image size, contour counts, smoothing).
    """

    name: str
    kind: str
    vertices: np.ndarray
    source: str = ""
    description: str = ""
    synthetic: dict | None = None
    extra: dict = field(default_factory=dict)

    @property
    def polygon(self):
        """The shapely Polygon of the vertices."""
        import shapely

        return shapely.Polygon(self.vertices)


def check_polygon(name: str, vertices: Any) -> np.ndarray:
    """Validate a polygon's vertices; return them as a counter-clockwise (v, 2) float64 array.

    Parameters
    ----------
    name : str
      The object, named in every error message.
    vertices : (v, 2) array_like of float
      Vertices in order (either orientation; closing repeat of the first vertex allowed).

    Returns
    -------
    vertices : (v, 2) float64
      Without consecutive repeats or a closing repeat, counter-clockwise.

    Raises
    ------
    UserError
      ``"<name>: ..."`` for non-numeric or non-finite coordinates, fewer than 3 distinct vertices,
      zero area, or a self-intersecting boundary.
    """
    import shapely
    from shapely.validation import explain_validity

    try:
        v = np.asarray(vertices, dtype=np.float64)
    except (TypeError, ValueError):
        raise UserError(f"{name}: polygon vertices must be a list of [x, y] numbers") from None
    if v.ndim != 2 or v.shape[1] != 2:
        raise UserError(f"{name}: polygon vertices must be a list of [x, y] pairs (got shape "
                        f"{tuple(v.shape)})")
    if not np.isfinite(v).all():
        raise UserError(f"{name}: polygon vertices contain NaN or infinite coordinates")
    # Drop consecutive repeats, including the closing repeat of the first vertex.
    if len(v):
        keep = np.any(v != np.roll(v, 1, axis=0), axis=1)
        if not keep.any():
            keep[0] = True
        v = v[keep]
    distinct = len(np.unique(v, axis=0)) if len(v) else 0
    if distinct < 3:
        raise UserError(f"{name}: a polygon needs at least 3 distinct vertices, got {distinct}")
    # Collinear: every vertex on the line from vertex 0 to the vertex farthest from it.
    rel = v - v[0]
    far = rel[np.argmax(np.hypot(rel[:, 0], rel[:, 1]))]
    cross = rel[:, 0] * far[1] - rel[:, 1] * far[0]
    if np.all(np.abs(cross) <= 1e-12 * float(far @ far)):
        raise UserError(f"{name}: the polygon has zero area (its vertices are collinear)")
    poly = shapely.Polygon(v)
    if not poly.is_valid:
        reason = explain_validity(poly)
        raise UserError(f"{name}: the polygon self-intersects or touches itself ({reason})")
    if not poly.area > 0.0:
        raise UserError(f"{name}: the polygon has zero area (its vertices are collinear)")
    if not poly.exterior.is_ccw:
        v = v[::-1].copy()
    return np.ascontiguousarray(v)


def regular_polygon(sides: int, circumradius: float, phase_deg: float = 0.0) -> np.ndarray:
    """Vertices of a regular polygon centred at the origin, counter-clockwise.

    Returns
    -------
    vertices : (sides, 2) float64
      Vertex k at angle ``phase + 360 k / sides`` degrees.
    """
    t = np.radians(float(phase_deg)) + 2.0 * np.pi * np.arange(int(sides)) / int(sides)
    return float(circumradius) * np.stack([np.cos(t), np.sin(t)], axis=1)


def rotate(vertices: np.ndarray, degrees: float) -> np.ndarray:
    """(v, 2) float64 vertices turned counter-clockwise about the origin."""
    a = math.radians(float(degrees))
    c, s = math.cos(a), math.sin(a)
    return np.asarray(vertices, dtype=np.float64) @ np.array([[c, s], [-s, c]])


def polygon_from_spec(name: str, spec: dict, source: str = "") -> Object2D:
    """A known object from its YAML mapping (see the module docstring).

    Raises
    ------
    UserError
      ``"<name>: ..."`` for a missing or malformed ``vertices`` / ``regular`` entry and for an
      invalid polygon (:func:`check_polygon`).
    """
    if not isinstance(spec, dict):
        raise UserError(f"{name}: expected a mapping with 'vertices' or 'regular' ({source})")
    unknown = set(spec) - {"description", "vertices", "regular", "rotate_deg", "synthetic", "kind"}
    if unknown:
        raise UserError(f"{name}: unknown keys {sorted(unknown)} in {source or 'its spec'}")
    if ("vertices" in spec) == ("regular" in spec):
        raise UserError(f"{name}: give exactly one of 'vertices' or 'regular'")
    if "regular" in spec:
        reg = spec["regular"] or {}
        try:
            sides = int(reg["sides"])
            radius = float(reg["circumradius"])
            phase = float(reg.get("phase_deg", 0.0))
        except (KeyError, TypeError, ValueError):
            raise UserError(f"{name}: 'regular' needs sides and circumradius numbers") from None
        if sides < 3 or not radius > 0:
            raise UserError(f"{name}: a regular polygon needs sides >= 3 and circumradius > 0")
        vertices = regular_polygon(sides, radius, phase)
    else:
        vertices = spec["vertices"]
    if spec.get("rotate_deg"):
        vertices = rotate(check_polygon(name, vertices), spec["rotate_deg"])
    kind = spec.get("kind", "known")
    if kind not in KINDS:
        raise UserError(f"{name}: kind must be one of {KINDS}, got {kind!r}")
    synthetic = spec.get("synthetic")
    if synthetic is not None and not isinstance(synthetic, dict):
        raise UserError(f"{name}: 'synthetic' must be a mapping with a 'rule'")
    return Object2D(
        name=name, kind=kind, vertices=check_polygon(name, vertices), source=source,
        description=str(spec.get("description", "")), synthetic=synthetic,
    )


def objects_dir() -> Path:
    """The folder of the known objects' YAML files: ``<config dir>/objects2d``."""
    from icrcage.config import config_dir

    return config_dir() / "objects2d"


def load_known(names, folder: str | Path | None = None) -> list[Object2D]:
    """The known objects ``names``, each read from ``<folder>/<name>.yaml``.

    Parameters
    ----------
    names : list of str
      Object names (file stems), in output order.
    folder : path, optional
      Default :func:`objects_dir`.
    """
    import yaml

    folder = Path(folder) if folder is not None else objects_dir()
    out = []
    seen = set()
    for name in names:
        name = str(name)
        if name in seen:
            raise UserError(f"{name}: listed twice among the known objects")
        seen.add(name)
        path = folder / f"{name}.yaml"
        if not path.is_file():
            known = sorted(p.stem for p in folder.glob("*.yaml")) if folder.is_dir() else []
            hint = f" (available: {', '.join(known)})" if known else ""
            raise UserError(f"{name}: no polygon file {path}{hint}")
        try:
            spec = yaml.safe_load(path.read_text(encoding="utf-8"))
        except yaml.YAMLError as exc:
            raise UserError(f"{path}: not valid YAML ({' '.join(str(exc).split())})") from None
        out.append(polygon_from_spec(name, spec, source=str(path)))
    return out
