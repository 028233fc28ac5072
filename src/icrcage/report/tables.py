"""Tables 1 and 2 of the thesis (section 3.2.5), regenerated from the ICR stage's summaries.

Input layout (see docs/CONTRACT.md): ``<summaries>/<object>/theta<θ>/<variant>/summary.json`` with the
variant directories named by the report config's ``variants`` mapping (``reference-t1``, ``cpu-t1``,
``cpu-t2``, ``cuda-t1``). One row per (object, θ): the best ICR (taken from the ``reference`` run,
or the first variant present), the reference run's total time in ms, the speed-ups of the other
variants against it, and beside it the thesis's published row for the same or the analogous object
(the config's ``analogues`` mapping). Anything not measured is the string ``"n/a"``; published
columns are empty where the thesis has no such object.

Outputs: ``<out>/<table>.csv`` (full precision) and ``<out>/<table>.md`` (two decimals, as the
thesis prints them), written atomically.
"""

from __future__ import annotations

import json
import logging
import math
import re
from pathlib import Path
from typing import Any

import pandas as pd

from icrcage.errors import UserError
from icrcage.markdown import pipe_table
from icrcage.outputs import atomic_write, output_set
from icrcage.report.published import load_published, report_cfg

log = logging.getLogger("icrcage.report")

NA = "n/a"

#: Variant roles in the order their columns appear; ``reference`` is the base of the speed-ups.
ROLES = ("reference", "cpu_t1", "cpu_t2", "cuda")

#: Output columns, in order.
COLUMNS = [
    "object",
    "triangles",
    "theta_deg",
    "best_h",
    "best_icr_size_1",
    "best_icr_size_2",
    "reference_ms",
    "speedup_cpu_t1",
    "speedup_cpu_t2",
    "speedup_cuda",
    "variants_agree",
    "published_object",
    "published_triangles",
    "published_best_h",
    "published_best_icr_size_1",
    "published_best_icr_size_2",
    "published_cpu_ms",
    "published_speedup_omp1",
    "published_speedup_omp2",
    "published_speedup_omp4",
    "published_speedup_gpu",
    "match",
    "comparison",
]

_THETA_DIR = re.compile(r"^theta(?P<value>[0-9]+(?:\.[0-9]+)?)$")


# --------------------------------------------------------------------------------------------------
# reading summaries


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_num(x: Any) -> bool:
    return (isinstance(x, (int, float)) and not isinstance(x, bool)) and math.isfinite(x)


def read_summary(path: Path) -> dict[str, Any]:
    """Read and check one ``summary.json``; raise :class:`UserError` ``"<path>: <reason>"`` if bad.

    Returns a flat dict: ``n_triangles`` int, ``theta_deg`` float, ``total_s`` float (timing_s.total),
    and ``best_h``, ``best_i``, ``best_j``, ``best_n1``, ``best_n2`` ints (None when the run found no
    ICR: ``best`` is null), ``best_q`` float or None, ``saturated`` bool or None.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise UserError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise UserError(f"{path}: expected a JSON object, got {type(data).__name__}")

    def need(cond: bool, what: str) -> None:
        if not cond:
            raise UserError(f"{path}: {what}")

    need(_is_int(data.get("n_triangles")) and data["n_triangles"] >= 0,
         "'n_triangles' missing or not a non-negative integer")
    need(_is_num(data.get("theta_deg")), "'theta_deg' missing or not a number")
    timing = data.get("timing_s")
    need(isinstance(timing, dict) and _is_num(timing.get("total")) and timing["total"] >= 0,
         "'timing_s.total' missing or not a non-negative number")
    need("best" in data, "'best' missing")
    best = data["best"]
    out: dict[str, Any] = {
        "n_triangles": int(data["n_triangles"]),
        "theta_deg": float(data["theta_deg"]),
        "total_s": float(timing["total"]),
        "saturated": data.get("saturated"),
    }
    if best is None:
        out.update(best_h=None, best_i=None, best_j=None, best_n1=None, best_n2=None, best_q=None)
    else:
        need(isinstance(best, dict), "'best' is neither an object nor null")
        for key in ("h", "i", "j", "n1", "n2"):
            need(_is_int(best.get(key)) and best[key] >= 0,
                 f"'best.{key}' missing or not a non-negative integer")
        out.update(best_h=best["h"], best_i=best["i"], best_j=best["j"],
                   best_n1=best["n1"], best_n2=best["n2"],
                   best_q=float(best["q"]) if _is_num(best.get("q")) else None)
    return out


def collect_summaries(root: Path, variants: dict[str, str]) -> pd.DataFrame:
    """Every ``<root>/<object>/theta<θ>/<variant>/summary.json`` whose variant the config names.

    ``variants`` maps role (``reference``, ``cpu_t1``, ``cpu_t2``, ``cuda``) to directory name.
    Returns one row per file: ``object``, ``theta_deg`` (float, from the summary, checked against
    the directory name), ``role``, ``path`` and the fields of :func:`read_summary`.
    """
    root = Path(root)
    if not root.is_dir():
        raise UserError(f"{root}: no such directory (expected <object>/theta<θ>/<variant>/summary.json)")
    role_of = {str(dirname): role for role, dirname in variants.items() if dirname}
    records = []
    for path in sorted(root.glob("*/*/*/summary.json")):
        variant_dir, theta_dir, obj_dir = path.parent, path.parent.parent, path.parent.parent.parent
        m = _THETA_DIR.match(theta_dir.name)
        if m is None:
            log.warning("skipping %s: %r is not theta<degrees>", path, theta_dir.name)
            continue
        role = role_of.get(variant_dir.name)
        if role is None:
            log.debug("skipping %s: variant %r not in report.variants", path, variant_dir.name)
            continue
        rec = read_summary(path)
        if abs(rec["theta_deg"] - float(m.group("value"))) > 1e-6:
            raise UserError(f"{path}: theta_deg {rec['theta_deg']:g} disagrees with its directory "
                            f"{theta_dir.name!r}")
        rec.update(object=obj_dir.name, role=role, path=str(path))
        records.append(rec)
    if not records:
        raise UserError(f"{root}: no summary.json under <object>/theta<θ>/<variant>/ for the variants "
                        f"{', '.join(sorted(role_of))}")
    log.info("read %d ICR summaries from %s", len(records), root)
    return pd.DataFrame.from_records(records)


def ply_face_count(path: Path) -> int:
    """Number of faces declared in a PLY file's header (ASCII or binary), without reading the body."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            if fh.readline().strip() != b"ply":
                raise UserError(f"{path}: not a PLY file")
            for _ in range(200):
                line = fh.readline()
                if not line or line.strip() == b"end_header":
                    break
                parts = line.split()
                if len(parts) == 3 and parts[0] == b"element" and parts[1] == b"face":
                    return int(parts[2])
    except OSError as exc:
        raise UserError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except ValueError:
        raise UserError(f"{path}: malformed PLY header") from None
    raise UserError(f"{path}: PLY header declares no faces")


def check_meshes(summaries: pd.DataFrame, meshes_dir: Path) -> None:
    """Check every summary's ``n_triangles`` against ``<meshes_dir>/<object>.ply``.

    A mismatch (an ICR result from another version of the mesh) is a :class:`UserError`; a missing
    mesh, or a mesh with no summaries, is logged as a warning.
    """
    meshes_dir = Path(meshes_dir)
    if not meshes_dir.is_dir():
        raise UserError(f"{meshes_dir}: no such directory")
    for obj, group in summaries.groupby("object", sort=True):
        ply = meshes_dir / f"{obj}.ply"
        if not ply.is_file():
            log.warning("no processed mesh %s for the ICR summaries of %s", ply, obj)
            continue
        n_faces = ply_face_count(ply)
        for _, rec in group.iterrows():
            if rec["n_triangles"] != n_faces:
                raise UserError(f"{rec['path']}: n_triangles {rec['n_triangles']} but {ply} has "
                                f"{n_faces} faces (ICR output of another mesh?)")
    have = set(summaries["object"])
    for ply in sorted(meshes_dir.glob("*.ply")):
        if ply.stem not in have:
            log.warning("mesh %s has no ICR summaries", ply)


# --------------------------------------------------------------------------------------------------
# building rows


def _key(rec: pd.Series | dict | None) -> tuple | None:
    if rec is None or rec["best_h"] is None or (isinstance(rec["best_h"], float) and math.isnan(rec["best_h"])):
        return None
    return tuple(int(rec[k]) for k in ("best_h", "best_i", "best_j", "best_n1", "best_n2"))


def _comparison(entry: dict | None) -> str:
    if not entry:
        return "no published analogue"
    if entry.get("same_object"):
        return "same object"
    origin = entry.get("origin")
    source = f"{origin} {entry['published']}" if origin else str(entry["published"])
    return f"different object (YCB analogue of {source})"


def _speedup(ref_s: float | None, var_s: float | None) -> float | str:
    if ref_s is None or var_s is None or var_s <= 0:
        return NA
    return ref_s / var_s


def _num(value: Any) -> Any:
    """A published value as a plain Python int/float."""
    if hasattr(value, "item"):
        value = value.item()
    return value


def build_rows(summaries: pd.DataFrame, cfg: dict[str, Any], published: pd.DataFrame) -> pd.DataFrame:
    """One row per (object, θ) with the columns :data:`COLUMNS` (dtype object).

    ``summaries`` is :func:`collect_summaries`' frame, ``cfg`` the effective report settings
    (:func:`~icrcage.report.published.report_cfg`), ``published`` :func:`load_published`'s frame.
    Speed-ups are ``reference total / variant total``; missing variants give ``"n/a"``.
    """
    analogues = cfg.get("analogues") or {}
    pub_index = {(row.object, int(row.theta_deg)): row for row in published.itertuples(index=False)}
    rows = []
    for (obj, theta), group in summaries.groupby(["object", "theta_deg"], sort=True):
        by_role = {rec["role"]: rec for _, rec in group.iterrows()}
        for role, recs in group.groupby("role"):
            if len(recs) > 1:  # cannot happen with one directory per variant; be explicit anyway
                raise UserError(f"{recs['path'].iloc[1]}: second summary for {obj} θ={theta:g} {role}")
        base = next(by_role[r] for r in ROLES if r in by_role)
        tri = {int(rec["n_triangles"]) for rec in by_role.values()}
        if len(tri) > 1:
            raise UserError(f"{base['path']}: variants of {obj} θ={theta:g} disagree on n_triangles {sorted(tri)}")
        ref = by_role.get("reference")
        ref_s = ref["total_s"] if ref is not None else None
        best = _key(base)
        keys = {_key(rec) for rec in by_role.values()}
        row: dict[str, Any] = {
            "object": obj,
            "triangles": int(base["n_triangles"]),
            "theta_deg": int(theta) if float(theta).is_integer() else float(theta),
            "best_h": best[0] if best else NA,
            "best_icr_size_1": best[3] if best else NA,
            "best_icr_size_2": best[4] if best else NA,
            "reference_ms": ref_s * 1000.0 if ref_s is not None else NA,
        }
        for role in ROLES[1:]:
            rec = by_role.get(role)
            row[f"speedup_{role}"] = _speedup(ref_s, rec["total_s"] if rec is not None else None)
        row["variants_agree"] = ("yes" if len(keys) == 1 else "no") if len(by_role) > 1 else NA
        if len(keys) > 1:
            log.warning("%s θ=%g: variants disagree on the best ICR: %s", obj, theta,
                        {r: _key(rec) for r, rec in by_role.items()})

        entry = analogues.get(obj)
        pub = pub_index.get((entry["published"], round(theta))) if entry else None
        if pub is not None and abs(pub.theta_deg - theta) > 1e-6:
            pub = None
        row["published_object"] = entry["published"] if entry else None
        for col in ("triangles", "best_h", "best_icr_size_1", "best_icr_size_2", "cpu_ms",
                    "speedup_omp1", "speedup_omp2", "speedup_omp4", "speedup_gpu"):
            row[f"published_{col}"] = _num(getattr(pub, col)) if pub is not None else None
        if pub is None:
            row["match"] = NA
        elif best is None:
            row["match"] = "no"
        else:
            same = (best[0] == pub.best_h
                    and sorted(best[3:5]) == sorted([pub.best_icr_size_1, pub.best_icr_size_2]))
            row["match"] = "yes" if same else "no"
        row["comparison"] = _comparison(entry)
        rows.append(row)
    return pd.DataFrame(rows, columns=COLUMNS, dtype=object)


def split_tables(rows: pd.DataFrame, cfg: dict[str, Any]) -> dict[str, pd.DataFrame]:
    """Assign rows to the config's tables: listed objects to their table, the rest to the ``"*"`` one.

    A table with a list keeps its objects in the list's order (Sphere S, M, L), the ``"*"`` table is
    alphabetical; within an object rows go by θ.
    """
    tables_cfg = cfg["tables"]
    wildcard = [name for name, t in tables_cfg.items() if t.get("objects") == "*"]
    if len(wildcard) > 1:
        raise UserError(f"report.tables: only one table may take objects '*' (have {', '.join(wildcard)})")
    listed: dict[str, str] = {}
    for name, t in tables_cfg.items():
        objs = t.get("objects")
        if objs == "*":
            continue
        if not isinstance(objs, (list, tuple)):
            raise UserError(f"report.tables.{name}.objects: expected a list of object names or '*'")
        for obj in objs:
            if obj in listed:
                raise UserError(f"report.tables: object {obj!r} is in both {listed[obj]} and {name}")
            listed[str(obj)] = name
    if not wildcard:
        stray = sorted(set(rows["object"]) - set(listed))
        if stray:
            log.warning("objects in no table (add them to report.tables.<table>.objects): %s",
                        ", ".join(stray))
    out = {}
    for name, t in tables_cfg.items():
        if t.get("objects") == "*":
            mask = ~rows["object"].isin(list(listed))
            out[name] = rows[mask].reset_index(drop=True)  # alphabetical, as the thesis's Table 1
            continue
        order = {str(o): k for k, o in enumerate(t["objects"])}
        missing = [o for o in order if o not in set(rows["object"])]
        if missing:
            log.warning("%s: no ICR summaries for %s", name, ", ".join(missing))
        sel = rows[rows["object"].isin(list(order))]
        rank = sel["object"].map(order).astype(int) * 10**6 + sel.index.to_numpy()  # list order, then θ
        out[name] = sel.loc[rank.sort_values(kind="stable").index].reset_index(drop=True)
    return out


# --------------------------------------------------------------------------------------------------
# writing


def _fmt(col: str, value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, float) and (col.endswith("_ms") or "speedup" in col):
        return f"{value:.2f}"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


_NOTES = """\
Regenerated from `{source}`; `reference_ms` is the total time of the `reference`
backend (single thread), `speedup_*` are ratios against it (`cpu_t1`, `cpu_t2`: the `cpu` backend with
1 and 2 threads; `cuda`: n/a unless a CUDA run exists). The `published_*` columns are the thesis's
numbers (section 3.2.5, C++ on an Intel Core i5 3.2 GHz and a GeForce GTX 760; its speed-ups are
against its own single-thread CPU time), printed beside the same or the analogous object only: times
are not comparable across the two machines. `match`: best h and the two region sizes (as an unordered
pair) equal the published ones. `variants_agree`: every variant found the same best ICR (h, i, j, sizes).
"""


def to_markdown(df: pd.DataFrame, title: str, source: str = "results/icr") -> str:
    """The table as Markdown (pandas ``to_markdown``, GitHub pipes), numbers as the thesis prints them."""
    shown = pd.DataFrame({c: [_fmt(c, v) for v in df[c]] for c in df.columns}, columns=list(df.columns))
    return f"# {title}\n\n{pipe_table(shown)}\n\n{_NOTES.format(source=source)}"


def write_table(df: pd.DataFrame, out_dir: Path, name: str, title: str,
                source: str = "results/icr") -> tuple[Path, Path]:
    """Write ``<out_dir>/<name>.csv`` and ``.md`` atomically; returns both paths.

    ``source`` (the summaries folder) is named in the Markdown notes.
    """
    out_dir = Path(out_dir)
    csv_path, md_path = out_dir / f"{name}.csv", out_dir / f"{name}.md"
    with output_set():  # the csv and its Markdown, together
        atomic_write(csv_path, df.to_csv(index=False, lineterminator="\n"))
        atomic_write(md_path, to_markdown(df, title, source))
    log.info("wrote %s and %s (%d rows)", csv_path, md_path, len(df))
    return csv_path, md_path


def make_tables(summaries_dir: Path, out_dir: Path, cfg: dict[str, Any] | None = None,
                meshes_dir: Path | None = None) -> dict[str, pd.DataFrame]:
    """Read the summaries, build every configured table and write it; returns table name -> frame.

    ``cfg`` is the ``report`` config section (merged over the defaults here); ``meshes_dir``, when
    given, is checked against the summaries' triangle counts (:func:`check_meshes`).
    """
    cfg = report_cfg(cfg)
    summaries = collect_summaries(Path(summaries_dir), cfg["variants"])
    if meshes_dir is not None:
        check_meshes(summaries, Path(meshes_dir))
    rows = build_rows(summaries, cfg, load_published())
    tables = split_tables(rows, cfg)
    with output_set():  # every table of the stage, or none
        for name, df in tables.items():
            title = cfg["tables"][name].get("title") or name
            label = re.sub(r"^table(\d+)$", r"Table \1", name)
            write_table(df, Path(out_dir), name, f"{label} (regenerated): {title}",
                        str(summaries_dir))
    return tables
