"""Unknown objects (thesis Figure 15): binary silhouette images turned into simple polygons.

As in the thesis, the outline comes from OpenCV's ``findContours``. Sources:

* any folder of images a user names (``features.silhouettes.folders``: ``{path, first, files,
  required}``; every file with an image suffix, sorted by name, the ``first`` of them, or exactly
  the ``files`` listed, in that order; the object's name is the file stem), e.g. ``data/mpeg7``
  (ten MPEG-7 CE-Shape-1 silhouettes, the paper preset's unknown objects; see its README.md);
* the silhouettes that scikit-image ships (``features.silhouettes.skimage: [horse]``:
  ``skimage.data.horse``).

Foreground: the image is scaled to [0, 1] and split at ``threshold``; the side that covers most of
the image border is the background, so white-on-black and black-on-white both work. Only the outer
contour of the largest shape is kept: several disconnected shapes log a warning naming the object,
holes are dropped with a warning (an object is a simple polygon), an image without a shape is a
UserError.

The raw contour runs through the centres of boundary pixels: a staircase, the "zig-zag contours"
the thesis blames for its poor results on curvy unknown objects (its normals jump by 90 degrees
from one pixel to the next). With ``smoothing.enabled`` (default) the contour is resampled by arc
length every ``resample_px`` pixels, smoothed along itself by a circular Gaussian of
``sigma_px`` pixels, and simplified (Douglas-Peucker, ``simplify_px``); the raw polygon is kept for
the comparison figure (:func:`icrcage.grasp2d.figures.smoothing_figure`). Images larger than
``max_pixels`` are refused from their header, before decoding; images with a side longer than
``max_side`` pixels are downscaled first (the outline is resampled anyway). Finally the polygon is
centred on its bounding box, the image's y axis turned upward (so the shape is not mirrored) and
scaled so that its longer side is ``size`` units.
"""

from __future__ import annotations

import contextlib
import logging
from pathlib import Path

import numpy as np

from icrcage.errors import UserError

from .objects import Object2D, check_polygon

log = logging.getLogger("icrcage.grasp2d")

#: Optional folders found missing (warned about once per process).
_WARNED: set[str] = set()

IMAGE_SUFFIXES = (".png", ".gif", ".bmp", ".jpg", ".jpeg", ".tif", ".tiff", ".pbm", ".pgm", ".ppm")

def with_defaults(cfg: dict | None) -> dict:
    """``cfg`` (a partial ``features.silhouettes``) over the section's defaults of
    config/features/default.yaml, nested mappings merged key by key."""
    from icrcage.config import merge_defaults, section_defaults

    return merge_defaults(section_defaults("features")["silhouettes"], cfg)


def _limit(cfg: dict, key: str) -> int:
    """``max_side`` or ``max_pixels`` of a merged ``cfg``, checked (also by the section's schema,
    :class:`~icrcage.grasp2d.settings.Silhouettes`; an image read on its own comes here)."""
    value = cfg[key]
    if isinstance(value, bool) or not isinstance(value, int) or value < 16:
        raise UserError(f"features.silhouettes.{key}={value!r}: expected an integer >= 16")
    return value


@contextlib.contextmanager
def _pillow_limit(max_pixels: int | None):
    """Pillow's decompression-bomb limit set to ``max_pixels`` (None: off) for a block: this
    module applies its own limit, from the header, with a message naming the config key."""
    from PIL import Image

    saved = Image.MAX_IMAGE_PIXELS
    Image.MAX_IMAGE_PIXELS = max_pixels
    try:
        yield Image
    finally:
        Image.MAX_IMAGE_PIXELS = saved


def image_size(path: Path) -> tuple[int, int] | None:
    """(width, height) from an image file's header, without decoding it (None: not known)."""
    try:
        with _pillow_limit(None) as Image, Image.open(path) as im:
            return int(im.size[0]), int(im.size[1])
    except Exception:  # not an image Pillow knows: cv2 decides below
        return None


def downscale(name: str, image: np.ndarray, max_side: int) -> np.ndarray:
    """``image`` shrunk (area averaging) so that its longer side is at most ``max_side`` pixels.

    The outline is resampled along its length anyway, so a finer image only costs memory: a
    20000 x 20000 silhouette as float64 alone is 3.2 GB.

    Returns
    -------
    image : (h', w') array, the dtype of ``image`` (the same array when already small enough)
    """
    h, w = image.shape[:2]
    if max(h, w) <= max_side:
        return image
    import cv2

    scale = max_side / max(h, w)
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    if image.dtype == bool:
        image = image.astype(np.uint8) * 255
    small = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    log.info("%s: %d x %d image downscaled to %d x %d (features.silhouettes.max_side=%d)", name,
             w, h, size[0], size[1], max_side)
    return small


def read_image(path: Path, max_side: int | None = None,
               max_pixels: int | None = None) -> np.ndarray:
    """A grayscale image as a 2D array (OpenCV, Pillow as a fallback for formats it lacks).

    An image of more than ``max_pixels`` pixels (from its header) is refused before it is
    decoded; one with a side longer than ``max_side`` is downscaled right after decoding (one
    byte per pixel), before anything else holds a copy. None: the value of
    config/features/default.yaml.
    """
    import cv2

    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such image file")
    given = {k: v for k, v in (("max_side", max_side), ("max_pixels", max_pixels)) if v is not None}
    merged = with_defaults(given)
    limits = {k: _limit(merged, k) for k in ("max_side", "max_pixels")}
    size = image_size(path)
    if size is not None and size[0] * size[1] > limits["max_pixels"]:
        raise UserError(f"{path}: {size[0]} x {size[1]} pixels, more than "
                        f"features.silhouettes.max_pixels={limits['max_pixels']} (downscale the "
                        "image, or raise the limit)")
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        try:
            with _pillow_limit(limits["max_pixels"]) as Image, Image.open(path) as im:
                img = np.asarray(im.convert("L"))
        except Exception as exc:  # Pillow raises many kinds of errors on bad files
            raise UserError(f"{path}: cannot read the image ({type(exc).__name__})") from None
    return downscale(str(path), np.asarray(img), limits["max_side"])


def foreground_mask(name: str, image: np.ndarray, threshold: float = 0.5) -> np.ndarray:
    """(h, w) bool foreground of a grayscale or binary image (background = the border's majority).

    Raises
    ------
    UserError
      ``"<name>: ..."`` for a non-2D image or an image of one value (no shape).
    """
    a = np.asarray(image)
    if a.ndim == 3 and a.shape[2] in (3, 4):
        a = a[..., :3].mean(axis=2)
    if a.ndim != 2 or a.size == 0:
        raise UserError(f"{name}: expected a 2D grayscale image, got shape {tuple(a.shape)}")
    a = a.astype(np.float64)
    lo, hi = float(a.min()), float(a.max())
    if not hi > lo:
        raise UserError(f"{name}: no shape in the image (every pixel has the value {lo:g})")
    bright = (a - lo) / (hi - lo) > float(threshold)
    border = np.concatenate([bright[0], bright[-1], bright[:, 0], bright[:, -1]])
    return ~bright if border.mean() > 0.5 else bright


def outer_contours(name: str, mask: np.ndarray) -> tuple[np.ndarray, int, int, float]:
    """The outer contour of the largest shape in ``mask``.

    Returns
    -------
    contour : (k, 2) float64
      Pixel centres (column, row) along the outline, as OpenCV gives them.
    shapes : int
      Disconnected shapes found.
    holes : int
      Holes of the kept shape (ignored).
    kept_fraction : float
      The kept shape's area over all shapes' area.
    """
    import cv2

    padded = np.pad(mask.astype(np.uint8), 2)  # shapes touching the border get closed outlines
    contours, hierarchy = cv2.findContours(padded, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    if not contours:
        raise UserError(f"{name}: no shape in the image")
    hierarchy = hierarchy[0]
    outer = [k for k in range(len(contours)) if hierarchy[k][3] < 0]
    # Outlines through pixel centres under-count a shape by about half its outline (a 1-pixel
    # speck has area 0), so the outline length is added before shapes are compared.
    areas = np.array([cv2.contourArea(contours[k]) + 0.5 * len(contours[k]) + 1.0
                      for k in outer])
    best = outer[int(np.argmax(areas))]
    holes = sum(1 for k in range(len(contours)) if hierarchy[k][3] == best)
    contour = contours[best][:, 0, :].astype(np.float64) - 2.0
    return contour, len(outer), holes, float(areas.max() / areas.sum())


def _largest_valid(name: str, vertices: np.ndarray, what: str) -> np.ndarray:
    """Repair a self-touching outline (1-pixel necks) by keeping its largest valid piece."""
    import shapely

    poly = shapely.Polygon(vertices)
    if poly.is_valid:
        return vertices
    fixed = shapely.make_valid(poly)
    parts = [g for g in getattr(fixed, "geoms", [fixed]) if g.geom_type == "Polygon"]
    if not parts:
        raise UserError(f"{name}: the {what} outline has no area")
    piece = max(parts, key=lambda g: g.area)
    if piece.area < 0.99 * sum(g.area for g in parts):
        log.warning("%s: the %s outline touches itself; keeping its largest piece (%.1f%% of the "
                    "area)", name, what, 100.0 * piece.area / sum(g.area for g in parts))
    return np.asarray(piece.exterior.coords)[:-1]


def resample_closed(points: np.ndarray, spacing: float) -> np.ndarray:
    """A closed polyline resampled at equal arc-length steps of about ``spacing``.

    Returns
    -------
    samples : (m, 2) float64, m >= 8
    """
    closed = np.vstack([points, points[:1]])
    seg = np.hypot(*np.diff(closed, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    m = max(8, int(round(cum[-1] / spacing)))
    s = np.arange(m) * (cum[-1] / m)
    return np.stack([np.interp(s, cum, closed[:, 0]), np.interp(s, cum, closed[:, 1])], axis=1)


def smooth_outline(points: np.ndarray, resample_px: float, sigma_px: float,
                   simplify_px: float) -> np.ndarray:
    """Resample, Gaussian-smooth (circular) and simplify a closed outline, in pixel units.

    Returns
    -------
    vertices : (v, 2) float64
    """
    import shapely
    from scipy.ndimage import gaussian_filter1d

    samples = resample_closed(points, resample_px)
    if sigma_px > 0:
        samples = gaussian_filter1d(samples, sigma_px / resample_px, axis=0, mode="wrap")
    if simplify_px > 0:
        simple = shapely.Polygon(samples).simplify(simplify_px, preserve_topology=True)
        if simple.geom_type == "Polygon" and not simple.is_empty:
            samples = np.asarray(simple.exterior.coords)[:-1]
    return samples


def silhouette_object(name: str, image: np.ndarray, cfg: dict | None = None,
                      source: str = "") -> Object2D:
    """An unknown object from one image.

    Parameters
    ----------
    name : str
    image : (h, w) array
      Grayscale or binary image.
    cfg : dict
      ``features.silhouettes`` (threshold, size, smoothing).
    source : str
      Where the image came from (recorded, and named in errors).
    """
    cfg = with_defaults(cfg)
    smoothing = cfg["smoothing"]
    label = f"{name} ({source})" if source else name
    shape = [int(x) for x in np.asarray(image).shape[:2]]
    image = downscale(label, np.asarray(image), _limit(cfg, "max_side"))
    mask = foreground_mask(label, image, cfg["threshold"])
    contour, shapes, holes, kept = outer_contours(label, mask)
    if shapes > 1:
        log.warning("%s: %d disconnected shapes in the image; keeping the largest (%.1f%% of the "
                    "foreground)", label, shapes, 100.0 * kept)
    if holes:  # a change of the shape the user gave: a warning
        log.warning("%s: %d hole(s) in the shape dropped: an object is a simple polygon", label,
                    holes)
    # Image rows grow downward: flip y so that the object is not mirrored.
    raw = contour * np.array([1.0, -1.0])
    if len(np.unique(raw, axis=0)) < 3:
        raise UserError(f"{label}: the shape is too small for a polygon ({len(raw)} pixels "
                        "on its outline)")
    raw = _largest_valid(label, _drop_repeats(raw), "raw")
    if smoothing["enabled"]:
        poly = smooth_outline(raw, float(smoothing["resample_px"]), float(smoothing["sigma_px"]),
                              float(smoothing["simplify_px"]))
        poly = _largest_valid(label, poly, "smoothed")
    else:
        poly = raw
    lo, hi = raw.min(axis=0), raw.max(axis=0)
    centre = (lo + hi) / 2.0
    scale = float(cfg["size"]) / float(max(hi - lo))
    raw_v = check_polygon(label, (raw - centre) * scale)
    vertices = check_polygon(label, (poly - centre) * scale)
    extra = {
        "image_shape": shape, "contour_image_shape": [int(x) for x in image.shape[:2]],
        "shapes": int(shapes), "holes": int(holes), "scale_units_per_px": scale,
        "raw_vertices": raw_v, "smoothing": dict(smoothing),
    }
    return Object2D(name=name, kind="unknown", vertices=vertices, source=source,
                    description=f"silhouette of {source or name}", extra=extra)


def _drop_repeats(points: np.ndarray) -> np.ndarray:
    """Drop consecutive repeated points of a pixel outline (OpenCV repeats them on 1-px spurs)."""
    keep = np.any(points != np.roll(points, 1, axis=0), axis=1)
    return points[keep] if keep.any() else points[:1]


def image_files(folder: Path, first: int | None = None) -> list[Path]:
    """The image files of a folder, sorted by name, the ``first`` of them."""
    files = sorted((p for p in Path(folder).iterdir()
                    if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES), key=lambda p: p.name)
    return files[:first] if first is not None else files


def listed_files(folder: Path, names) -> list[Path]:
    """The files ``names`` (a list of file names) of ``folder``, in that order; a missing one is a
    UserError naming it (a folder entry with ``files`` pins exactly which images a run uses)."""
    if not isinstance(names, (list, tuple)) or not all(isinstance(n, str) and n for n in names):
        raise UserError(f"{folder}: 'files' must be a list of file names, got {names!r}")
    paths = [Path(folder) / n for n in names]
    for path in paths:
        if not path.is_file():
            raise UserError(f"{path}: no such silhouette image (listed in "
                            "features.silhouettes.folders)")
    return paths


def silhouette_sources(cfg: dict | None) -> list[tuple[str, str, object]]:
    """Every silhouette the config names, cheaply (no image is read).

    Returns
    -------
    sources : list of (name, source, loader)
      ``loader()`` returns the image array.
    """
    cfg = with_defaults(cfg)
    _limit(cfg, "max_side"), _limit(cfg, "max_pixels")  # a bad value: one line, up front
    out: list[tuple[str, str, object]] = []
    for item in cfg.get("skimage") or []:
        item = str(item)
        out.append((item, f"skimage.data.{item}", _skimage_loader(item)))
    for entry in cfg.get("folders") or []:
        if isinstance(entry, str):
            entry = {"path": entry}
        if not isinstance(entry, dict) or "path" not in entry:
            raise UserError(f"features.silhouettes.folders: expected {{path, first, files, required}}, "
                            f"got {entry!r}")
        folder = Path(str(entry["path"]))
        first = entry.get("first")
        if first is not None and (not isinstance(first, int) or first < 1):
            raise UserError(f"{folder}: 'first' must be a positive integer, got {first!r}")
        if not folder.is_dir():
            if entry.get("required", True):
                raise UserError(f"{folder}: no such folder of silhouette images")
            if str(folder) not in _WARNED:  # the Snakefile lists sources more than once
                _WARNED.add(str(folder))
                log.warning("%s: no such folder; its silhouettes are skipped (required: false)",
                            folder)
            continue
        listed = entry.get("files")
        if listed is not None:
            files = listed_files(folder, listed)
        else:
            files = image_files(folder, first)
        if not files:
            raise UserError(f"{folder}: no image files ({', '.join(IMAGE_SUFFIXES)})")
        for path in files:
            out.append((path.stem, str(path), _file_loader(path, cfg)))
    return out


def _skimage_loader(item: str):
    def load():
        from skimage import data

        fn = getattr(data, item, None)
        if fn is None or not callable(fn):
            raise UserError(f"{item}: scikit-image has no image skimage.data.{item}")
        return np.asarray(fn())

    return load


def _file_loader(path: Path, cfg: dict):
    return lambda: read_image(path, _limit(cfg, "max_side"), _limit(cfg, "max_pixels"))


def load_silhouettes(cfg: dict | None) -> list[Object2D]:
    """Every unknown object of ``features.silhouettes``, in config order."""
    cfg = with_defaults(cfg)
    return [silhouette_object(name, loader(), cfg, source)
            for name, source, loader in silhouette_sources(cfg)]
