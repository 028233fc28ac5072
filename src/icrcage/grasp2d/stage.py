"""The feature-table stage: objects -> contacts -> the eight features and the labels, per grasp.

``build_table(section)`` returns the table (one row per object and grasp ``i < j``) and what the
figures and the JSON files need; ``run_stage(section, tracking)`` writes

* ``<out_dir>/features.parquet``: columns ``object``, ``kind``, ``i``, ``j``, ``pa_x`` ... ``nb_y``,
  ``f_fc`` ... ``f_id``, ``f_pc`` (the partial-cage score read from ``cage_dir``, NaN where not
  computed) and one ``label_<dataset>`` per label source (NaN where unlabelled);
* ``<out_dir>/datasets.csv`` and ``datasets.md``: the size of every label dataset, D_S beside the
  thesis's (with the reasons for the difference);
* ``<objects_dir>/<object>.json``: polygon, contact points, normals, edges;
* the figures (:mod:`.figures`) under ``<figures_dir>``,

all atomically, and logs the parameters, dataset sizes and figures to MLflow
(:func:`icrcage.tracking.stage_run`). ``object_names`` and ``output_files`` list the outputs
without computing anything, and ``input_files`` the files it reads, for the Snakefile.
"""

from __future__ import annotations

import io
import json
import logging
import time
from pathlib import Path

import numpy as np

from icrcage.errors import UserError

from .contacts import Contacts, contact_points, grasp_pairs
from .features import FEATURES, FeatureSettings, compute_features
from .labels import SYNTHETIC, THESIS_DS, ds_report, label_column, read_label_files, synthetic_labels
from .objects import Object2D, load_known
from .settings import (  # noqa: F401 - object_names re-exported
    PHYSICS_DATASET, check_section, check_unique, merged, object_names)

log = logging.getLogger("icrcage.grasp2d")

POSITION_COLUMNS = ("pa_x", "pa_y", "na_x", "na_y", "pb_x", "pb_y", "nb_x", "nb_y")

def settings_of(section: dict) -> FeatureSettings:
    """The feature parameters of a (merged) section, checked."""
    return FeatureSettings.from_section(section)


def _contact_settings(section: dict) -> tuple[int, float]:
    """Contacts per object and the first one's offset of a checked section."""
    c = section["contacts"]
    return c["n"], float(c["offset"])


# --------------------------------------------------------------------------------------------
# objects


def load_objects(section: dict) -> list[Object2D]:
    """The known polygons and the unknown silhouettes of a (merged) section, in table order."""
    from .silhouettes import load_silhouettes

    known = load_known(section["known"] or [])
    unknown = load_silhouettes(section["silhouettes"])
    objects = known + unknown
    check_unique([o.name for o in objects])
    if not objects:
        raise UserError("features: no objects (features.known and features.silhouettes are empty)")
    return objects


# --------------------------------------------------------------------------------------------
# the table


def build_table(section: dict | None = None, objects: list[Object2D] | None = None,
                progress: bool = True):
    """Compute the feature table.

    Parameters
    ----------
    section : dict
      The ``features`` config section (merged over config/features/default.yaml).
    objects : list of Object2D, optional
      Use these objects instead of loading them from the section.
    progress : bool
      Log one line per object.

    Returns
    -------
    table : pandas.DataFrame
    info : dict
      ``objects`` (list of Object2D), ``contacts`` (name -> Contacts), ``ds`` (the D_S report),
      ``datasets`` (name -> size), ``timing_s``.
    """
    import pandas as pd

    section = check_section(section)
    settings = settings_of(section)
    n, offset = _contact_settings(section)
    t0 = time.perf_counter()
    if objects is None:
        objects = load_objects(section)
    t_load = time.perf_counter() - t0
    i, j = grasp_pairs(n)
    m = len(i)
    contacts: dict[str, Contacts] = {}
    parts = []
    ds_counts = {}
    use_ds = bool(section["labels"]["synthetic"])
    ds_col = []
    for k, obj in enumerate(objects, 1):
        t1 = time.perf_counter()
        c = contact_points(obj.vertices, n, offset, name=obj.name)
        contacts[obj.name] = c
        feats = compute_features(obj.polygon, c, settings, pairs=(i, j))
        part = {
            "object": np.full(m, obj.name, dtype=object),
            "kind": np.full(m, obj.kind, dtype=object),
            "i": i.astype(np.int32), "j": j.astype(np.int32),
            "pa_x": c.points[i, 0], "pa_y": c.points[i, 1],
            "na_x": c.normals[i, 0], "na_y": c.normals[i, 1],
            "pb_x": c.points[j, 0], "pb_y": c.points[j, 1],
            "nb_x": c.normals[j, 0], "nb_y": c.normals[j, 1],
        }
        part.update({f: feats[f] for f in FEATURES})
        parts.append(part)
        if use_ds:
            ds = synthetic_labels(obj, c, i, j)
            ds_col.append(ds)
            if obj.kind == "known":
                ds_counts[obj.name] = {"zero": int((ds == 0).sum()), "nonzero": int((ds > 0).sum())}
        if progress:
            log.info("features: %s (%d/%d, %s): %d grasps in %.2f s", obj.name, k, len(objects),
                     obj.kind, m, time.perf_counter() - t1)
    columns = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
    rows = len(columns["i"])
    datasets: dict[str, int] = {}
    if use_ds:
        columns[f"label_{SYNTHETIC}"] = np.concatenate(ds_col)
        datasets[SYNTHETIC] = int(np.isfinite(columns[f"label_{SYNTHETIC}"]).sum())
    blocks = {obj.name: (k * m, n) for k, obj in enumerate(objects)}
    if section["labels"]["physics"]:
        columns[f"label_{PHYSICS_DATASET}"] = partial_cage_column(
            section["labels"]["physics"], objects, blocks, i, j, rows, column="label",
            what="physics label table")
        datasets[PHYSICS_DATASET] = int(np.isfinite(columns[f"label_{PHYSICS_DATASET}"]).sum())
    files = read_label_files(section["labels"]["files"],
                             {obj.name: n for obj in objects})
    for name, labels in files.items():
        columns[f"label_{name}"] = label_column(labels, blocks, rows)
        datasets[name] = len(labels)
    f_pc = partial_cage_column(section["cage_dir"], objects, blocks, i, j, rows)
    table = pd.DataFrame(columns)
    table.insert(table.columns.get_loc(FEATURES[-1]) + 1, "f_pc", f_pc)  # beside the features
    for col in ("object", "kind"):
        table[col] = table[col].astype(str)
    info = {
        "objects": objects, "contacts": contacts,
        "ds": ds_report(ds_counts) if use_ds else None,
        "datasets": datasets,
        "timing_s": {"load": t_load, "total": time.perf_counter() - t0},
        "settings": settings,
    }
    return table, info


def partial_cage_column(cage_dir, objects: list[Object2D], blocks: dict, i: np.ndarray,
                        j: np.ndarray, rows: int, column: str = "score",
                        what: str = "partial-cage table") -> np.ndarray:
    """(rows,) float64 column f_pc: the partial-cage score of every grasp (thesis §3.1).

    Read from ``<cage_dir>/<object>.parquet`` (the cage stage's tables, columns ``i``, ``j``,
    ``score``) for each object that has one; NaN for grasps without a score (objects without a
    table, grasps the table did not sample, ``cage_dir`` None). ``column``/``what``: another
    per-object table's column (label_D_P: the physics stage's ``label``).
    """
    out = np.full(rows, np.nan)
    if not cage_dir:
        return out
    import pandas as pd

    n = int(max(i.max(), j.max())) + 1 if len(i) else 0
    index = np.full((n, n), -1, dtype=np.int64)
    index[i, j] = np.arange(len(i))
    for obj in objects:
        path = Path(cage_dir) / f"{obj.name}.parquet"
        if not path.is_file():
            continue
        try:
            cage = pd.read_parquet(path, columns=["i", "j", column])
        except Exception as exc:  # a damaged or foreign file
            raise UserError(f"{path}: not a {what} ({' '.join(str(exc).split())})") from None
        ci, cj = cage["i"].to_numpy(), cage["j"].to_numpy()
        if len(ci) and (min(ci.min(), cj.min()) < 0 or max(ci.max(), cj.max()) >= n):
            raise UserError(f"{path}: contact indices outside 0..{n - 1} (made with other "
                            "features.contacts?)")
        lo, hi = np.minimum(ci, cj), np.maximum(ci, cj)
        start, _ = blocks[obj.name]
        out[start + index[lo, hi]] = cage[column].to_numpy(dtype=np.float64)
    return out


# --------------------------------------------------------------------------------------------
# outputs


def object_json(obj: Object2D, c: Contacts) -> dict:
    """The ``<object>.json`` layout: the polygon and its contact points."""
    poly = obj.polygon
    out = {
        "name": obj.name, "kind": obj.kind, "source": obj.source, "description": obj.description,
        "vertices": obj.vertices.tolist(),
        "area": float(poly.area), "perimeter": float(poly.length),
        "centroid": [float(poly.centroid.x), float(poly.centroid.y)],
        "contacts": {
            "n": c.n, "points": c.points.tolist(), "normals": c.normals.tolist(),
            "edges": c.edges.tolist(), "arc": c.arc.tolist(), "vertex": c.vertex.tolist(),
        },
    }
    if obj.synthetic:
        out["synthetic"] = obj.synthetic
    extra = {k: v for k, v in obj.extra.items() if k != "raw_vertices"}
    if extra:
        out["silhouette"] = extra
    return out


def datasets_rows(info: dict) -> list[dict]:
    """Rows of ``datasets.csv``: every label dataset's size, D_S beside the thesis's."""
    rows = []
    ds = info["ds"]
    if ds is not None:
        ours, thesis = ds["ours"], ds["thesis"]
        rows.append({"dataset": SYNTHETIC, "grasps": ours["total"], "nonzero": ours["nonzero"],
                     "zero": ours["zero"], "nonzero_objects": ours["nonzero_objects"],
                     "thesis_grasps": thesis["total"], "thesis_nonzero": thesis["nonzero"],
                     "thesis_zero": thesis["zero"]})
    for name, size in info["datasets"].items():
        if name != SYNTHETIC:
            rows.append({"dataset": name, "grasps": size, "nonzero": "", "zero": "",
                         "nonzero_objects": "", "thesis_grasps": "", "thesis_nonzero": "",
                         "thesis_zero": ""})
    return rows


def datasets_markdown(info: dict) -> str:
    """``datasets.md``: the dataset sizes and, for D_S, per-object counts and the explanation."""
    import pandas as pd

    from icrcage.markdown import document, pipe_table

    shown = {"dataset": "dataset", "grasps": "grasps", "nonzero": "non-zero", "zero": "zero",
             "thesis_grasps": "thesis grasps", "thesis_nonzero": "thesis non-zero",
             "thesis_zero": "thesis zero"}
    sizes = pd.DataFrame(datasets_rows(info), columns=list(shown)).rename(columns=shown)
    parts = [pipe_table(sizes, ["left"] + ["right"] * (len(shown) - 1))]
    ds = info["ds"]
    if ds is not None:
        per_object = pd.DataFrame([(name, v["zero"], v["nonzero"])
                                   for name, v in ds["per_object"].items()],
                                  columns=["object", "zero", "non-zero"])
        parts += ["## D_S per object", pipe_table(per_object, ["left", "right", "right"]),
                  "## Why D_S differs from the thesis",
                  "\n".join(f"- {text}" for text in ds["explanation"])]
    return document("Label datasets of the feature table", *parts)


def _csv_text(rows: list[dict]) -> str:
    import csv

    buf = io.StringIO()
    if rows:
        writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    return buf.getvalue()


def parquet_bytes(table) -> bytes:
    """The table as Parquet (pyarrow), in memory, for an atomic write."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    buf = io.BytesIO()
    pq.write_table(pa.Table.from_pandas(table, preserve_index=False), buf)
    return buf.getvalue()


def figure_files(section: dict | None, names: list[str] | None = None) -> list[str]:
    """The figure files the stage writes (names only; cheap)."""
    from .figures import figure_names

    section = merged(section)
    if not section["figures"]["enabled"]:
        return []
    names = object_names(section) if names is None else names
    folder = Path(section["figures_dir"])
    return [str(folder / f) for f in figure_names(section, names)]


def input_files(section: dict | None) -> list[str]:
    """The files the stage reads (cheap): the known objects' YAML files, the silhouette images of
    the folders, the label files. scikit-image's bundled silhouettes are package data."""
    from .objects import objects_dir
    from .silhouettes import silhouette_sources

    section = merged(section)
    folder = objects_dir()
    out = [str(folder / f"{name}.yaml") for name in section["known"] or []]
    out += [src for _, src, _ in silhouette_sources(section["silhouettes"])
            if not src.startswith("skimage.data.")]
    labels = [str(p) for p in section["labels"]["files"]]
    missing = [p for p in labels if not Path(p).is_file()]
    if missing:
        # the user's survey files: nothing in the workflow makes them, so say so up front
        raise UserError(f"features.labels.files: {', '.join(missing)}: no such file")
    return out + labels


def output_files(section: dict | None) -> dict[str, list[str]]:
    """Every file the stage writes, by role: ``table``, ``datasets``, ``objects``, ``figures``."""
    section = merged(section)
    names = object_names(section)
    out = Path(section["out_dir"])
    return {
        "table": [str(out / "features.parquet")],
        "datasets": [str(out / "datasets.csv"), str(out / "datasets.md")],
        "objects": [str(Path(section["objects_dir"]) / f"{n}.json") for n in names],
        "figures": figure_files(section, names),
    }


def run_stage(section: dict | None = None, tracking: dict | None = None,
              params: dict | None = None) -> dict:
    """Compute the table and write every output; returns a summary dict.

    Parameters
    ----------
    section : dict
      The ``features`` section.
    tracking : dict
      The ``tracking`` section (MLflow), default config/tracking/default.yaml.
    params : dict
      What to log as the run's parameters (default: the merged section).
    """
    from icrcage.outputs import atomic_write, output_set
    from icrcage.tracking import stage_run

    # Impossible values fail before an MLflow run is opened.
    section = check_section(section)
    with stage_run("features", params=params or section, tracking=tracking) as run:
        table, info = build_table(section)
        out = Path(section["out_dir"])
        with output_set():  # the table, the object files and the figures, or none
            atomic_write(out / "datasets.csv", _csv_text(datasets_rows(info)))
            atomic_write(out / "datasets.md", datasets_markdown(info))
            objects_dir = Path(section["objects_dir"])
            for obj in info["objects"]:
                text = json.dumps(object_json(obj, info["contacts"][obj.name]), indent=1)
                atomic_write(objects_dir / f"{obj.name}.json", text + "\n")
            figures = []
            if section["figures"]["enabled"]:
                from .figures import draw_all

                t = time.perf_counter()
                figures = draw_all(table, info, section)
                info["timing_s"]["figures"] = time.perf_counter() - t
            atomic_write(out / "features.parquet", parquet_bytes(table))  # the marker, last
        metrics = {
            "objects_known": sum(o.kind == "known" for o in info["objects"]),
            "objects_unknown": sum(o.kind == "unknown" for o in info["objects"]),
            "grasps": len(table),
            "datasets": info["datasets"],
            "timing_s": info["timing_s"],
        }
        ds = info["ds"]
        if ds is not None:
            metrics["D_S"] = ds["ours"]
            metrics["D_S_thesis"] = ds["thesis"]
            log.info("features: D_S has %d grasps (%d non-zero on %d objects + %d zero); the "
                     "thesis: %d (%d non-zero on %d objects + %d zero); see %s",
                     ds["ours"]["total"], ds["ours"]["nonzero"], ds["ours"]["nonzero_objects"],
                     ds["ours"]["zero"], THESIS_DS["total"], THESIS_DS["nonzero"],
                     THESIS_DS["nonzero_objects"], THESIS_DS["zero"], out / "datasets.md")
        run.log_metrics(metrics)
        for path in [out / "datasets.csv", out / "datasets.md"]:
            run.log_artifact(path, "features")
        for path in figures:
            run.log_artifact(path, "figures")
        log.info("features: %d objects, %d grasps -> %s in %.1f s", len(info["objects"]),
                 len(table), out / "features.parquet", info["timing_s"]["total"])
    return {"rows": len(table), "objects": [o.name for o in info["objects"]],
            "datasets": info["datasets"], "ds": ds, "figures": [str(p) for p in figures]}
