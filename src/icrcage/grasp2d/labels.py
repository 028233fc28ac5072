"""Grasp-quality labels: the synthetic dataset D_S of thesis Appendix D, and user label files.

D_S (:func:`synthetic_labels`)
  * score 0 for every grasp with both contacts on one edge of the polygon, on every known object
    (the vertex rule of :mod:`.contacts` puts a contact on a corner on both of its edges);
  * non-zero scores on five objects, by the rule named in the object's YAML (``synthetic.rule``):

    ``circle``    precondition: the normals more than 90 degrees apart (``n_a . n_b < 0``);
                  ``score = 0.5 (-n_a . n_b) + 0.5 (d_a + d_b) / L_e``, ``d_x`` the distance from
                  the contact to the nearer end of its edge, L_e the polygon's edge length;
    ``opposing``  (square, diamond) precondition: the contacts on a pair of opposing edges
                  (``synthetic.pairs``); ``score = 0.5 score_dist + 0.5 score_center`` with
                  ``score_dist = 1 - (|p_a - p_b| - L_e) / (L_d - L_e)`` and
                  ``score_center = 1 - (|p_a| + |p_b| - L_e) / (L_d - L_e)`` (object centre at the
                  origin);
    ``concave``   (hConcaveSmall, vConcaveSmall) the ``opposing`` rule on its opposing parallel
                  edges, and for one contact in each of the two notches (``synthetic.notches``)
                  ``score = 0.3 + 0.7 (1 - |d_sa| |d_sb| / L_e^2)``, ``d_s`` the distance to the main
                  axis (``synthetic.axis``). ``L_e`` here is ``synthetic.notch_length``: we take the
                  notch's half-opening (the largest ``|d_s|`` in the notch), so that the score spans
                  [0.3, 1] as its ``0.3 + 0.7 x`` form suggests; with the body's edge length every
                  notch grasp would score above 0.97.

    A contact on a corner counts on both edges (:mod:`.contacts`); a grasp meeting a precondition
    in several ways takes the larger score. Every other grasp is unlabelled (NaN), not part of D_S.

User label files (:func:`read_label_file`)
  One CSV per dataset, header ``object,i,j,label`` (other columns are ignored), one grasp per row:
  ``label`` in [0, 1] (the survey's five labels are 0, 0.25, 0.5, 0.75, 1), ``i != j`` contact
  indices of a known or unknown object of the table (``(j, i)`` is the same grasp as ``(i, j)``).
  The dataset is named after the file stem: column ``label_<stem>`` of the feature table. Every
  problem is a UserError ``<file>:<line>: <reason>``: a missing column, an unknown object, an index
  that is not an integer or out of range, ``i = j``, a label that is not a number in [0, 1], and the
  same grasp listed twice with different labels.
"""

from __future__ import annotations

import csv
import logging
import math
import re
from pathlib import Path

import numpy as np

from icrcage.errors import UserError

from .contacts import Contacts, on_edges, same_edge
from .objects import Object2D

#: D_S in the thesis (§4.5.1, Figure 16, Appendix D).
THESIS_DS = {"nonzero": 9915, "zero": 8948, "total": 18863, "nonzero_objects": 5}

log = logging.getLogger("icrcage.grasp2d")

SYNTHETIC = "D_S"
#: Margin of the circle's "normals more than 90 degrees apart" test (on the dot product).
ANGLE_TOLERANCE = 1e-9
COLUMNS = ("object", "i", "j", "label")
_NAME = re.compile(r"^[A-Za-z0-9_.\-]+$")


# --------------------------------------------------------------------------------------------
# D_S


def _norm(v: np.ndarray) -> np.ndarray:
    return np.hypot(v[..., 0], v[..., 1])


def _opposing_scores(P: np.ndarray, i, j, edges, spec: dict, name: str) -> np.ndarray:
    """Square rule on the pairs of opposing edges of ``spec``; NaN where no pair applies."""
    le, ld = float(spec["edge_length"]), float(spec["diagonal"])
    if not ld > le:
        raise UserError(f"{name}: synthetic.diagonal must exceed synthetic.edge_length")
    centre = np.asarray(spec.get("centre", [0.0, 0.0]), dtype=np.float64)
    out = np.full(len(i), np.nan)
    for pair in spec.get("pairs") or []:
        e1, e2 = (int(e) for e in pair)
        hit = (on_edges(edges, i, [e1]) & on_edges(edges, j, [e2])) | (
            on_edges(edges, i, [e2]) & on_edges(edges, j, [e1]))
        pa, pb = P[i[hit]] - centre, P[j[hit]] - centre
        score_dist = 1.0 - (_norm(pa - pb) - le) / (ld - le)
        score_center = 1.0 - (_norm(pa) + _norm(pb) - le) / (ld - le)
        out[hit] = np.fmax(out[hit], 0.5 * score_dist + 0.5 * score_center)
    return out


def _circle_scores(vertices: np.ndarray, contacts: Contacts, i, j) -> np.ndarray:
    P, N = contacts.points, contacts.normals
    nv = len(vertices)
    lengths = _norm(np.roll(vertices, -1, axis=0) - vertices)
    le = float(lengths.mean())
    # Distance to the nearer end of the contact's edge (0 for a contact on a corner).
    e = contacts.edges[:, 1]
    end_dist = np.minimum(_norm(P - vertices[e]), _norm(P - vertices[(e + 1) % nv]))
    end_dist = np.where(contacts.vertex >= 0, 0.0, end_dist)
    dot = (N[i] * N[j]).sum(axis=1)
    score = 0.5 * (-dot) + 0.5 * (end_dist[i] + end_dist[j]) / le
    # Normals exactly 90 degrees apart (edges four apart on the 16-gon) give a dot product of
    # +-1e-17: rounding must not decide the precondition, so "more than 90 degrees" has a margin.
    return np.where(dot < -ANGLE_TOLERANCE, score, np.nan)


def _concave_scores(P: np.ndarray, i, j, edges, spec: dict, name: str) -> np.ndarray:
    out = _opposing_scores(P, i, j, edges, spec, name)
    notches = spec.get("notches") or []
    if len(notches) != 2:
        raise UserError(f"{name}: synthetic.notches must list the edges of exactly two notches")
    axis = spec.get("axis")
    if axis not in ("x", "y"):
        raise UserError(f"{name}: synthetic.axis must be 'x' or 'y', got {axis!r}")
    le = float(spec["notch_length"])
    centre = np.asarray(spec.get("centre", [0.0, 0.0]), dtype=np.float64)
    # Distance to the x axis is |y|, to the y axis |x|.
    d_s = np.abs((P - centre)[:, 1 if axis == "x" else 0])
    n1, n2 = notches
    hit = (on_edges(edges, i, n1) & on_edges(edges, j, n2)) | (
        on_edges(edges, i, n2) & on_edges(edges, j, n1))
    score = 0.3 + 0.7 * (1.0 - d_s[i[hit]] * d_s[j[hit]] / le**2)
    out[hit] = np.fmax(out[hit], score)
    return out


def synthetic_labels(obj: Object2D, contacts: Contacts, i: np.ndarray,
                     j: np.ndarray) -> np.ndarray:
    """D_S labels of the grasps ``(i, j)`` of one object.

    Parameters
    ----------
    obj : Object2D
      Its ``synthetic`` mapping picks the non-zero rule (None: zero-score grasps only).
    contacts : Contacts
    i, j : (m,) int64

    Returns
    -------
    labels : (m,) float64
      0 for both contacts on one edge, the rule's score in [0, 1] where its precondition holds,
      NaN elsewhere (unlabelled).
    """
    if obj.kind != "known":
        return np.full(len(i), np.nan)
    spec = obj.synthetic or {}
    rule = spec.get("rule")
    P = contacts.points
    if rule is None:
        out = np.full(len(i), np.nan)
    elif rule == "circle":
        out = _circle_scores(obj.vertices, contacts, i, j)
    elif rule == "opposing":
        out = _opposing_scores(P, i, j, contacts.edges, spec, obj.name)
    elif rule == "concave":
        out = _concave_scores(P, i, j, contacts.edges, spec, obj.name)
    else:
        raise UserError(f"{obj.name}: unknown synthetic.rule {rule!r} "
                        "(choose from circle, opposing, concave)")
    out = np.clip(out, 0.0, 1.0)
    out[same_edge(contacts.edges, i, j)] = 0.0
    return out


def ds_report(per_object: dict[str, dict]) -> dict:
    """D_S's size beside the thesis's, with the reasons for the difference.

    Parameters
    ----------
    per_object : dict
      object -> {"zero": int, "nonzero": int}

    Returns
    -------
    report : dict
      ``ours`` and ``thesis`` counts (nonzero, zero, total, nonzero_objects), ``per_object``,
      ``explanation`` (list of str).
    """
    zero = int(sum(v["zero"] for v in per_object.values()))
    nonzero = int(sum(v["nonzero"] for v in per_object.values()))
    ours = {"nonzero": nonzero, "zero": zero, "total": zero + nonzero,
            "nonzero_objects": int(sum(1 for v in per_object.values() if v["nonzero"]))}

    def count(name, key):
        v = per_object.get(name)
        return f"{v[key]:,}" if v else "n/a"

    explanation = [
        f"Zero-score grasps: {zero:,} here against {THESIS_DS['zero']:,}. They are the contact "
        "pairs that share an edge, summed over the known objects, so they depend on how the 100 "
        "contacts fall on each edge, hence on coordinates the thesis does not print: only the "
        f"square and the diamond are fully specified ({count('square', 'zero')} and "
        f"{count('diamond', 'zero')} here: 4 x C(25, 2) = 1,200 each); the other shapes are "
        "designed here (config/objects2d).",
        f"Non-zero grasps: {nonzero:,} here against {THESIS_DS['nonzero']:,}. The square and the "
        f"diamond give {count('square', 'nonzero')} and {count('diamond', 'nonzero')} (2 pairs of "
        "opposing edges x 25 x 25 = 1,250 each, fixed by the specification); the circle "
        f"{count('circle', 'nonzero')} (normals more than 90 degrees apart, about 7/16 of all "
        "pairs whatever the placement); hConcaveSmall and vConcaveSmall "
        f"{count('hConcaveSmall', 'nonzero')} and {count('vConcaveSmall', 'nonzero')} on the "
        "shapes designed here.",
        f"The thesis's figure leaves about {THESIS_DS['nonzero'] - 2500 - 2200:,} grasps (9,915 - "
        "2,500 - about 2,200) to its two concave objects, about 2,600 each. With a contacts on "
        "each of two parallel edges and b in each of two notches (a + b <= 50 of the 100), the "
        "rule scores a^2 + b^2 <= 2,500 pairs: the thesis must have counted more edge pairs as "
        "'opposing' (every pair of antiparallel edges, say) or counted differently; the text "
        f"does not say which. Our D_S is {zero + nonzero:,} grasps against "
        f"{THESIS_DS['total']:,}.",
    ]
    return {"ours": ours, "thesis": dict(THESIS_DS), "per_object": per_object,
            "explanation": explanation}


# --------------------------------------------------------------------------------------------
# user label files


def dataset_name(path: Path) -> str:
    """The dataset's name: the file stem (letters, digits, ``_ . -``); D_S is reserved."""
    stem = Path(path).stem
    if not _NAME.match(stem):
        raise UserError(f"{path}: a label file's name becomes its dataset name: use letters, "
                        "digits, '_', '.' or '-'")
    if stem == SYNTHETIC:
        raise UserError(f"{path}: the dataset name {SYNTHETIC} is reserved for the synthetic "
                        "labels (rename the file)")
    return stem


def read_label_file(path: str | Path, n_contacts: dict[str, int]) -> dict[tuple[str, int, int], float]:
    """Read and validate one label CSV.

    Parameters
    ----------
    path : path
    n_contacts : dict
      object name -> number of contact points (the objects of the table).

    Returns
    -------
    labels : dict
      ``(object, i, j)`` with ``i < j`` -> label in [0, 1].
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such label file")
    out: dict[tuple[str, int, int], float] = {}
    first_line: dict[tuple[str, int, int], int] = {}
    try:
        # utf-8-sig: a byte-order mark (spreadsheet exports) is not part of the first column
        fh = open(path, newline="", encoding="utf-8-sig")
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror})") from None
    with fh:
        reader = csv.reader(fh)
        try:
            header = next(reader)
        except StopIteration:
            raise UserError(f"{path}:1: empty file (expected the header "
                            f"{','.join(COLUMNS)})") from None
        except (csv.Error, UnicodeDecodeError) as exc:
            raise UserError(f"{path}:1: not a CSV file ({exc})") from None
        header = [h.strip() for h in header]
        missing = [c for c in COLUMNS if c not in header]
        if missing:
            raise UserError(f"{path}:1: missing column(s) {', '.join(missing)} (the header must "
                            f"name {','.join(COLUMNS)})")
        col = {c: header.index(c) for c in COLUMNS}
        while True:
            try:
                row = next(reader)
            except StopIteration:
                break
            except (csv.Error, UnicodeDecodeError) as exc:
                raise UserError(f"{path}:{reader.line_num}: not valid CSV ({exc})") from None
            line = reader.line_num
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != len(header):
                raise UserError(f"{path}:{line}: {len(row)} fields, the header has {len(header)}")
            obj = row[col["object"]].strip()
            if obj not in n_contacts:
                raise UserError(f"{path}:{line}: unknown object {obj!r}")
            n = n_contacts[obj]
            idx = []
            for key in ("i", "j"):
                text = row[col[key]].strip()
                try:
                    value = int(text)
                except ValueError:
                    raise UserError(f"{path}:{line}: {key}={text!r} is not an integer") from None
                if not 0 <= value < n:
                    raise UserError(f"{path}:{line}: {key}={value} out of range 0..{n - 1} "
                                    f"(object {obj!r} has {n} contact points)")
                idx.append(value)
            i, j = idx
            if i == j:
                raise UserError(f"{path}:{line}: i = j = {i} is not a grasp (two different "
                                "contacts needed)")
            text = row[col["label"]].strip()
            try:
                label = float(text)
            except ValueError:
                raise UserError(f"{path}:{line}: label={text!r} is not a number") from None
            if not (math.isfinite(label) and 0.0 <= label <= 1.0):
                raise UserError(f"{path}:{line}: label {text} outside [0, 1]")
            key = (obj, min(i, j), max(i, j))
            if key in out and out[key] != label:
                raise UserError(f"{path}:{line}: grasp ({obj}, {key[1]}, {key[2]}) is labelled "
                                f"{label:g} here and {out[key]:g} on line {first_line[key]}")
            if key not in out:
                out[key] = label
                first_line[key] = line
    if not first_line:
        log.warning("%s: no label rows after the header: its dataset is empty", path)
    return out


def read_label_files(paths, n_contacts: dict[str, int]) -> dict[str, dict]:
    """Every label file the config names: dataset name -> labels (see :func:`read_label_file`)."""
    datasets: dict[str, dict] = {}
    where: dict[str, Path] = {}
    for p in paths or []:
        path = Path(str(p))
        name = dataset_name(path)
        if name in datasets:
            raise UserError(f"{path}: dataset name {name!r} already taken by {where[name]}")
        datasets[name] = read_label_file(path, n_contacts)
        where[name] = path
    return datasets


def pair_index(i: np.ndarray, j: np.ndarray, n: int) -> np.ndarray:
    """(m,) int64 position of grasp ``(i, j)``, ``i < j``, in the row-major order of
    :func:`~.contacts.grasp_pairs` for ``n`` contacts."""
    i = np.asarray(i, dtype=np.int64)
    j = np.asarray(j, dtype=np.int64)
    return i * n - i * (i + 1) // 2 + (j - i - 1)


def label_column(labels: dict, blocks: dict[str, tuple[int, int]], rows: int) -> np.ndarray:
    """(rows,) float64 column of one dataset over the feature table, NaN where unlabelled.

    Parameters
    ----------
    labels : dict
      ``(object, i, j) -> label`` with ``i < j``.
    blocks : dict
      object -> (first row in the table, number of contacts); each object's rows are its grasps
      in :func:`~.contacts.grasp_pairs` order.
    rows : int
      Rows of the table.
    """
    out = np.full(rows, np.nan)
    if not labels:
        return out
    keys = list(labels)
    names = np.array([k[0] for k in keys])
    i = np.array([k[1] for k in keys], dtype=np.int64)
    j = np.array([k[2] for k in keys], dtype=np.int64)
    values = np.fromiter(labels.values(), dtype=np.float64, count=len(keys))
    for name in np.unique(names):
        sel = names == name
        start, n = blocks[str(name)]
        out[start + pair_index(i[sel], j[sel], n)] = values[sel]
    return out
