"""The learning stage (thesis §4.5): its steps, and all of them in one process.

Steps, each one ``icrcage learn <step>`` and one kind of Snakemake job, each in its module:

* ``cv`` (:func:`.cv.run_cv`): k-fold CV of one structure on one dataset, optionally without one
  feature (ablation); writes ``cv.json`` (per-fold and mean metrics, loss curves, features used),
  ``oof.parquet`` (object, i, j, label, fold, prediction: the out-of-fold predictions) and
  ``models.pt`` (the fold networks) under :func:`.settings.cv_dir`;
* ``predict`` (:func:`.prediction.run_predict`): the best structure trained on every row of a
  dataset, predicting every grasp of the feature table, with its fallback networks for grasps
  that lack a feature;
* ``tables`` (:func:`.tables.run_tables`): Tables 6, 7, 11 and the comparisons (``compare_*``),
  beside the published values (package data);
* ``figures`` (:func:`.figures.run_figures`): Figures 17 and 18 and the best grasps per object
  (Figures 19–40).

The section's schema and the names of the result files are :mod:`.settings`; the datasets and
the feature table :mod:`.datasets`; training :mod:`.train`. Every step is an MLflow stage run
(``icrcage.stage=learn``, tag ``icrcage.learn.step``); a ``cv`` job nests one run per fold under
its stage run (:func:`icrcage.tracking.child_run`).
"""

from __future__ import annotations

from .cv import run_cv
from .datasets import SYNTHETIC, dataset_list
from .figures import run_figures
from .prediction import run_predict
from .settings import ablation_features, check_section
from .tables import run_tables


def run_all(section: dict, features: dict, table_path, objects: list[str], objects_dir,
            cage_enabled: bool = False, tracking: dict | None = None) -> None:
    """Every step, one after the other in this process (``icrcage learn all``): the structures
    on D_S, the best structure on every other dataset, the ablations, the final networks, the
    tables and the figures."""
    s = check_section(section)
    sets = [d.name for d in dataset_list(features, s)]
    if SYNTHETIC in sets:
        for name in s["structures"]:
            run_cv(s, features, table_path, SYNTHETIC, name, tracking=tracking)
    for d in sets:
        if d != SYNTHETIC:
            run_cv(s, features, table_path, d, s["best"], tracking=tracking)
        for f in ablation_features(s, cage_enabled):
            run_cv(s, features, table_path, d, s["best"], drop=f, tracking=tracking)
        run_predict(s, features, table_path, d, tracking=tracking)
    run_tables(s, features, table_path, cage_enabled, tracking)
    run_figures(s, features, table_path, objects, objects_dir, tracking)
