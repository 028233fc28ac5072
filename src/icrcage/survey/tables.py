"""Tables and a figure from the rater files of ``survey.raters`` (thesis §4.5.1, Tables 3–5, 8–10,
Figure 17), written by ``icrcage survey tables``.

The rater files are read by the one reader of label files (:func:`icrcage.grasp2d.labels.read_label_files`,
checked against the feature table's objects and contacts), so a file the features stage accepts is
a file these tables accept. Under ``survey.tables_dir``:

* ``survey_raters``: per rater, the grasps labelled, the mean label, the **consistency** on the
  grasps the plan showed twice (from ``duplicates_D_<rater>.csv`` beside the rater file: the RMSE
  between a grasp's repeated answers over every pair of them, the thesis's "duplicated error", and
  the share of repeats with identical answers), and the agreement with the predictions of the
  ``survey.predictions`` network (n, accuracy, macro F1, RMSE);
* ``survey_agreement``: for every pair of raters, on their common grasps, accuracy, macro F1 and
  the RMSE of the class values (the summary of Tables 3–5);
* ``survey_alpha``: Krippendorff's alpha (ordinal, and interval for comparison; the
  ``krippendorff`` package) over all raters and every grasp at least two of them labelled — an
  agreement figure the thesis does not report — and, on the grasps every rater labelled, how many
  got one class from all (the thesis: 540) and how many got a negative (worst, bad) and a positive
  (good, best) class (the thesis: 137);
* ``survey_compare_<a>_vs_<b>`` (Tables 3–5) and ``survey_compare_<a>_vs_P_<predictions>``
  (Tables 8–10: a rater's labels against a network trained on other labels), the confusion
  matrices and F1 of :func:`icrcage.learn.compare.compare_sources`;

and ``fig17_survey_classes.png`` under ``survey.figures_dir``: the classes of every rater and of the
network on the raters' grasps (Figure 17). With no rater file, ``survey_raters``,
``survey_agreement`` and ``survey_alpha`` say so in one line and nothing else is written.
"""

from __future__ import annotations

import itertools
import logging
from pathlib import Path

import numpy as np

from icrcage.errors import UserError

from .settings import check_section, duplicates_file, rater_files

log = logging.getLogger("icrcage.survey")

SUMMARY_TABLES = ("survey_raters", "survey_agreement", "survey_alpha")
NO_RATERS = "No rater files (survey.raters is empty): no survey tables."


def rater_names(survey: dict) -> list[str]:
    """The dataset name (file stem) of every rater file, in order."""
    from icrcage.grasp2d.labels import dataset_name

    return [dataset_name(p) for p in rater_files(check_section(survey)["raters"])]


def output_files(survey: dict) -> list[str]:
    """Every file :func:`run_tables` writes for this section (cheap: no file is read)."""
    s = check_section(survey)
    out, names = Path(s["tables_dir"]), rater_names(s)
    stems = list(SUMMARY_TABLES)
    if names:
        stems += [f"survey_compare_{a}_vs_{b}" for a, b in itertools.combinations(names, 2)]
        stems += [f"survey_compare_{a}_vs_P_{s['predictions']}" for a in names]
    files = [str(out / f"{stem}.{ext}") for stem in stems for ext in ("csv", "md")]
    if names:
        files.append(str(Path(s["figures_dir"]) / "fig17_survey_classes.png"))
    return files


def n_contacts(table) -> dict[str, int]:
    """object -> contacts, from the feature table (every pair i < j of n contacts is a row)."""
    last = table.groupby("object", sort=False)["j"].max()
    return {str(k): int(v) + 1 for k, v in last.items()}


def label_matrix(labels: dict[str, dict]):
    """(grasps, raters) DataFrame of labels, NaN where a rater did not label a grasp; the index
    is (object, i, j), sorted."""
    import pandas as pd

    columns = {name: pd.Series(d, dtype=np.float64) for name, d in labels.items()}
    frame = pd.DataFrame(columns).sort_index()
    frame.index = frame.index.set_names(["object", "i", "j"])
    return frame


def consistency(path: Path) -> dict:
    """The rater's consistency on repeated grasps, from ``duplicates_D_<rater>.csv``.

    Returns ``duplicates`` (grasps shown more than once), ``consistency_rmse`` (RMSE between the
    answers of a grasp over every pair of them) and ``identical_share``; NaN without the file.
    """
    import pandas as pd

    if not path.is_file():
        return {"duplicates": 0, "consistency_rmse": float("nan"), "identical_share": float("nan")}
    try:
        frame = pd.read_csv(path, dtype={"labels": str})
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise UserError(f"{path}: cannot read ({exc})") from None
    if "labels" not in frame.columns:
        raise UserError(f"{path}: no column 'labels' (a duplicates file of `icrcage survey export`)")
    diffs, identical = [], []
    for line, text in enumerate(frame["labels"].fillna(""), start=2):
        try:
            values = np.array([float(v) for v in str(text).split(";") if v], dtype=np.float64)
        except ValueError:
            raise UserError(f"{path}:{line}: labels {text!r} are not numbers joined by ';'") from None
        a, b = np.triu_indices(len(values), k=1)
        diffs.append(values[a] - values[b])
        identical.append(bool(np.all(values == values[0])) if len(values) else True)
    d = np.concatenate(diffs) if diffs else np.empty(0)
    return {"duplicates": len(frame),
            "consistency_rmse": float(np.sqrt(np.mean(d ** 2))) if len(d) else float("nan"),
            "identical_share": float(np.mean(identical)) if identical else float("nan")}


def alpha_row(matrix) -> dict:
    """Krippendorff's alpha over the raters of ``matrix`` (grasps x raters, NaN = unlabelled), and
    the unanimous / controversial counts on the grasps every rater labelled."""
    import krippendorff

    from icrcage.learn.compare import quality_classes

    values = matrix.to_numpy(dtype=np.float64)
    pairable = (np.isfinite(values).sum(axis=1) >= 2)
    row = {"raters": matrix.shape[1], "grasps_rated_twice_or_more": int(pairable.sum()),
           "alpha_ordinal": float("nan"), "alpha_interval": float("nan")}
    if matrix.shape[1] >= 2 and pairable.any():
        data = values[pairable].T  # krippendorff: raters x units
        for level in ("ordinal", "interval"):
            try:
                row[f"alpha_{level}"] = float(krippendorff.alpha(reliability_data=data,
                                                                 level_of_measurement=level))
            except (ValueError, ZeroDivisionError) as exc:  # one value only: alpha undefined
                log.warning("survey tables: Krippendorff's alpha (%s) undefined: %s", level, exc)
    full = np.isfinite(values).all(axis=1)
    classes = np.stack([quality_classes(values[full, k]) for k in range(values.shape[1])], axis=1) \
        if full.any() else np.empty((0, values.shape[1]), dtype=np.int8)
    row["grasps_rated_by_all"] = int(full.sum())
    row["unanimous_class"] = int((classes == classes[:, :1]).all(axis=1).sum()) if len(classes) else 0
    row["negative_and_positive"] = int(((classes <= 1).any(axis=1) & (classes >= 3).any(axis=1)).sum())
    return row


def _write_note(out: Path, stem: str, title: str, columns: list[str], note: str) -> list[Path]:
    """A table with no rows: the CSV's header, and the Markdown's empty table and its one note."""
    import pandas as pd

    from icrcage.learn.tables import write_table

    return write_table(pd.DataFrame(columns=columns), out, stem, title, [note])


RATER_COLUMNS = ["rater", "grasps", "mean_label", "duplicates", "consistency_rmse", "identical_share",
                 "vs_P_n", "vs_P_accuracy", "vs_P_macro_f1", "vs_P_rmse"]
PAIR_COLUMNS = ["rater_a", "rater_b", "n", "accuracy", "macro_f1", "rmse_class_values", "rmse"]
ALPHA_COLUMNS = ["raters", "grasps_rated_twice_or_more", "alpha_ordinal", "alpha_interval",
                 "grasps_rated_by_all", "unanimous_class", "negative_and_positive"]


def run_tables(survey: dict, features: dict, table_path, predictions_path,
               tracking: dict | None = None) -> list[Path]:
    """Write the survey tables and Figure 17 of the raters (see the module docstring); one MLflow
    stage run (``icrcage.stage=survey``) with the files as artifacts."""
    from icrcage.tracking import stage_run

    s = check_section(survey)
    with stage_run("survey", params=s, tracking=tracking, run_name="survey tables",
                   tags={"icrcage.survey.step": "tables"}) as run:
        written, metrics = write_tables(s, table_path, predictions_path)
        run.log_metrics(metrics)
        for p in written:
            run.log_artifact(p, "tables" if p.suffix in (".csv", ".md") else "figures")
    return written


def write_tables(s: dict, table_path, predictions_path) -> tuple[list[Path], dict]:
    """The files of :func:`run_tables` for the section ``s``; returns them and metrics."""
    import pandas as pd

    from icrcage.grasp2d.labels import read_label_files
    from icrcage.learn.compare import (CSV_COLUMNS, class_histogram_figure, compare_sources,
                                       write_comparison)
    from icrcage.learn.datasets import read_table
    from icrcage.learn.tables import write_table

    s = check_section(s)
    out, files = Path(s["tables_dir"]), rater_files(s["raters"])
    titles = {"survey_raters": "Survey raters: labels, consistency on duplicates, agreement with "
                               f"P_{s['predictions']}",
              "survey_agreement": "Survey: agreement between every pair of raters (Tables 3-5)",
              "survey_alpha": "Survey: Krippendorff's alpha over all raters"}
    columns = {"survey_raters": RATER_COLUMNS, "survey_agreement": PAIR_COLUMNS,
               "survey_alpha": ALPHA_COLUMNS}
    if not files:
        written = []
        for stem in SUMMARY_TABLES:
            written += _write_note(out, stem, titles[stem], columns[stem], NO_RATERS)
        log.info("survey tables: %s", NO_RATERS)
        return written, {"raters": 0}
    table = read_table(table_path)
    labels = read_label_files(files, n_contacts(table))
    matrix = label_matrix(labels)
    pname = f"P_{s['predictions']}"
    if not Path(predictions_path).is_file():
        raise UserError(f"{predictions_path}: no predictions of {s['predictions']} (run `icrcage "
                        f"learn predict --dataset {s['predictions']}` first)")
    pred = pd.read_parquet(predictions_path, columns=["object", "i", "j", "prediction"])
    pred = pred.set_index(["object", "i", "j"])["prediction"]
    predicted = pred.reindex(matrix.index).to_numpy(dtype=np.float64)
    written, raters, pairs = [], [], []
    for name, path in zip(matrix.columns, files):
        col = matrix[name].to_numpy(dtype=np.float64)
        res = compare_sources(col, predicted, name, pname)
        written += write_comparison(res, out, f"survey_compare_{name}_vs_{pname}",
                                    title=f"{name} (rows) vs the {pname} network (columns): "
                                          f"{res['n']} grasps (Tables 8-10)")
        raters.append({"rater": name, "grasps": int(np.isfinite(col).sum()),
                       "mean_label": float(np.nanmean(col)), **consistency(duplicates_file(path)),
                       "vs_P_n": res["n"], "vs_P_accuracy": res["accuracy"],
                       "vs_P_macro_f1": res["macro_f1"], "vs_P_rmse": res["rmse"]})
    for a, b in itertools.combinations(matrix.columns, 2):
        va, vb = matrix[a].to_numpy(dtype=np.float64), matrix[b].to_numpy(dtype=np.float64)
        stem = f"survey_compare_{a}_vs_{b}"
        if not (np.isfinite(va) & np.isfinite(vb)).any():
            written += _write_note(out, stem, f"{a} vs {b}", list(CSV_COLUMNS),
                                   "No common labelled grasps.")
            pairs.append({"rater_a": a, "rater_b": b, "n": 0})
            continue
        res = compare_sources(va, vb, a, b)
        written += write_comparison(res, out, stem, title=f"{a} (rows) vs {b} (columns): "
                                    f"{res['n']} common grasps (Tables 3-5)")
        pairs.append({"rater_a": a, "rater_b": b, "n": res["n"], "accuracy": res["accuracy"],
                      "macro_f1": res["macro_f1"],
                      "rmse_class_values": res["rmse_class_values"], "rmse": res["rmse"]})
    alpha = alpha_row(matrix)
    written += write_table(pd.DataFrame(raters, columns=RATER_COLUMNS), out, "survey_raters",
                           titles["survey_raters"],
                           ["consistency_rmse: RMSE between the answers a rater gave one grasp "
                            "that the plan showed twice (the thesis: 0.0693, 0.0981, 0.1059 for "
                            "D_a, D_b, D_c); identical_share: repeats answered identically.",
                            f"vs_P_*: the rater's labels (reference) against the predictions of "
                            f"the network trained on {s['predictions']}, five classes."])
    written += write_table(pd.DataFrame(pairs, columns=PAIR_COLUMNS), out, "survey_agreement",
                           titles["survey_agreement"],
                           ["Five classes of thesis Figure 17; macro_f1 = the thesis's Avg. F1; "
                            "rmse_class_values = its RMSE (Table 3: 0.2193, Table 4: 0.1917, "
                            "Table 5: 0.1879)."])
    written += write_table(pd.DataFrame([alpha], columns=ALPHA_COLUMNS), out, "survey_alpha",
                           titles["survey_alpha"],
                           ["Krippendorff's alpha (krippendorff package) over every grasp that "
                            "at least two raters labelled; 1 = perfect agreement, 0 = chance.",
                            "unanimous_class, negative_and_positive: on the grasps every rater "
                            "labelled (the thesis, three raters on 1,300 grasps: 540 and 137)."])
    shown = {name: matrix[name].to_numpy(dtype=np.float64) for name in matrix.columns}
    shown[pname] = predicted
    written.append(class_histogram_figure(
        shown, Path(s["figures_dir"]) / "fig17_survey_classes.png", dpi=s["dpi"],
        title=f"Survey grasps per quality class: the raters and the {pname} network "
              "(thesis Figure 17; numbers: counts)"))
    metrics = {"raters": len(files), "alpha_ordinal": alpha["alpha_ordinal"],
               **{f"{r['rater']}.consistency_rmse": r["consistency_rmse"] for r in raters}}
    log.info("survey tables: %d raters, alpha (ordinal) %.4f -> %s", len(files),
             alpha["alpha_ordinal"], out)
    return written, metrics
