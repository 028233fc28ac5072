"""The learning stage's ``figures`` step: every figure of thesis §4.5.

* Figure 17 (:func:`class_histogram`): the grasps per quality class of each label source and of
  each dataset's network;
* Figure 18 (:func:`loss_figure`): the training RMSE per L-BFGS iteration of each structure on D_S;
* Figures 19-40 (:mod:`.best_grasps`): per object, the k best grasps by each dataset's network.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from icrcage.errors import UserError

from . import datasets as ds
from .compare import class_histogram_figure, label_sources
from .files import read_cv
from .settings import check_section, cv_dir, merged, prediction_files

log = logging.getLogger("icrcage.learn")


def loss_figure(results: dict, path, dpi: int = 100) -> Path:
    """Figure 18: the training RMSE per L-BFGS iteration of each structure (fold 0, and the
    spread over the folds as a band)."""
    from icrcage.plotting import pyplot, save_png

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 5))
    cmap = plt.get_cmap("tab10")
    sizes = sorted({n[3:] for n in results}, key=lambda z: list(results).index(
        next(n for n in results if n[3:] == z)))
    for name, r in results.items():
        k = sizes.index(name[3:])  # one colour per size; N_t solid, N_m dashed
        curves = [c for c in r["loss_curves"] if c]
        if not curves:
            continue
        n = max(len(c) for c in curves)
        stack = np.array([c + [c[-1]] * (n - len(c)) for c in curves])
        x = np.arange(1, n + 1)
        style = "-" if name.startswith("N_t") else "--"
        ax.plot(x, np.median(stack, axis=0), style, color=cmap(k % 10), lw=1.2,
                label=f"{name} ({stack[:, -1].mean():.4f})")
        ax.fill_between(x, stack.min(axis=0), stack.max(axis=0), color=cmap(k % 10), alpha=0.10, lw=0)
    ax.set_yscale("log")
    ax.set_xlabel("L-BFGS iteration")
    ax.set_ylabel("training RMSE (median over folds; band: min-max)")
    ax.set_title("Figure 18: training loss of the network structures on D_S\n"
                 "(legend: final training RMSE, mean over folds; N_t solid, N_m dashed)",
                 fontsize=10)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return save_png(fig, Path(path), dpi)


def class_histogram(section: dict, features: dict, table, path, predictions_dir, dpi=100) -> Path:
    """Figure 17: the five classes per label source, and per network (P_<dataset>) on the grasps
    the user label files share — on D_S's grasps when there is no user file. ``table``: the
    feature table; ``predictions_dir``: the ``predict`` step's files (a missing one: no bars)."""
    import pandas as pd

    s = merged(section)
    sources = label_sources(table, features, s)
    user = [n for n in sources if n != ds.SYNTHETIC]
    where = np.zeros(len(table), dtype=bool)
    for n in user or list(sources):
        where |= np.isfinite(sources[n])
    shown = dict(sources)
    for d in ds.dataset_list(features, s):
        path_d = Path(predictions_dir) / f"{d.name}.parquet"
        if path_d.is_file():
            p = pd.read_parquet(path_d)["prediction"].to_numpy(dtype=np.float64)
            shown[f"P_{d.name}"] = np.where(where, p, np.nan)
    return class_histogram_figure(shown, path, dpi=dpi)


def _rated(predictions, name: str) -> bool:
    """Whether ``predictions`` has a finite prediction for a grasp of object ``name``."""
    import numpy as np

    rows = predictions.loc[predictions["object"] == name, "prediction"]
    return bool(np.isfinite(rows.to_numpy(dtype=np.float64)).any())


def _unrated_figure(object_json: dict, datasets: list[str], path: Path, dpi: int) -> Path:
    """The object alone, with why no network rates it (instead of its best-grasp panels)."""
    import numpy as np

    from icrcage.plotting import draw_polygon, pyplot, save_png

    fig, ax = pyplot().subplots(figsize=(3.2, 3.4))
    draw_polygon(ax, np.asarray(object_json["vertices"], dtype=np.float64), alpha=0.6)
    ax.set_title(f"{object_json.get('name', '')}: no prediction", fontsize=9)
    ax.text(0.5, 0.02, f"the networks of {', '.join(datasets)} use a feature\n"
            "this object lacks (learn.predict.fallback=false)", transform=ax.transAxes,
            ha="center", va="bottom", fontsize=7)
    return save_png(fig, path, dpi)


def run_figures(section: dict, features: dict, table_path, objects: list[str], objects_dir,
                tracking: dict | None = None) -> list[Path]:
    """The ``figures`` step, every figure of the stage under ``learn.figures_dir`` (none when
    ``learn.figures.enabled`` is false): Figure 17 (classes per label source and network, from
    the feature table at ``table_path`` and the predictions), Figure 18 (training loss of the
    structures on D_S, from their CV results) and Figures 19-40 (per object, the k best grasps
    by the network of each dataset; ``objects_dir``: the objects' JSON files)."""
    import pandas as pd

    from icrcage.outputs import output_set
    from icrcage.tracking import stage_run

    from .best_grasps import best_grasps_figure

    s = check_section(section)
    if not s["figures"]["enabled"]:
        log.info("learn: learn.figures.enabled is false: no figures")
        return []
    preds = {}
    for d in ds.dataset_list(features, s):
        path = prediction_files(s, d.name)[0]
        if not path.is_file():
            raise UserError(f"{path}: missing (run `icrcage learn predict --dataset {d.name}` first)")
        preds[d.name] = pd.read_parquet(path)
    structures = {name: read_cv(cv_dir(s, ds.SYNTHETIC, name)) for name in s["structures"]}
    table = ds.read_table(table_path)
    fig_dir, dpi = Path(s["figures_dir"]), s["figures"]["dpi"]
    written = []
    with stage_run("learn", params={"objects": objects, "k": s["best_grasps"]["k"],
                                    "datasets": list(preds), "structures": list(structures)},
                   tracking=tracking, run_name="learn figures",
                   tags={"icrcage.learn.step": "figures"}) as run:
        with output_set():  # every figure of the step, or none
            written.append(loss_figure(structures, fig_dir / "fig18_training_loss.png", dpi))
            written.append(class_histogram(s, features, table, fig_dir / "fig17_class_histogram.png",
                                           Path(s["out_dir"]) / "predictions", dpi))
            for name in objects:
                path = Path(objects_dir) / f"{name}.json"
                if not path.is_file():
                    raise UserError(f"{path}: missing (run `icrcage features` first)")
                obj = json.loads(path.read_text())
                out = fig_dir / f"fig_best_grasps_{name}.png"
                # With learn.predict.fallback=false a dataset's network cannot rate an object that
                # lacks one of its features (f_pc of a silhouette): no panel for it.
                usable = {d: p for d, p in preds.items() if _rated(p, name)}
                for d in sorted(set(preds) - set(usable)):
                    log.warning("learn: %s: no prediction of %s's network (a feature it uses is "
                                "missing for this object); no panel", name, d)
                if usable:
                    written.append(best_grasps_figure(obj, usable, out, k=s["best_grasps"]["k"],
                                                      dpi=dpi))
                else:
                    written.append(_unrated_figure(obj, sorted(preds), out, dpi))
        for out in written:
            run.log_artifact(out, "figures")
        log.info("learn: Figures 17, 18 and the best-grasp figures of %d objects -> %s",
                 len(objects), fig_dir)
    return written
