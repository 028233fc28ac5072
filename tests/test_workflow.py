"""The Snakemake workflow: lint, the DAGs of both experiments, the top-level CLI, and an end-to-end
run of the quick experiment (marked ``workflow``; select it with ``-m workflow``, skip it with
``-m "not workflow"``).

The end-to-end run copies the workflow (Snakefile, config/, workflow/, profiles/) into a temporary
folder and runs ``snakemake --cores 2 --config overrides="experiment=quick"`` there, with the
``icrcage`` of this interpreter's environment; results and the MLflow store stay in that folder.
``ICRCAGE_TEST_CORES`` changes the core count (e.g. 4, for four concurrent stage runs).
"""

from __future__ import annotations

import csv
import os
import re
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from icrcage import config, tracking

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
WORKFLOW_FILES = ("Snakefile", "config", "workflow", "profiles")
#: learning-stage jobs (thesis 4.5): the paper's 14 structures on D_S and the eight ablations (nine
#: with f_pc when the cage stage runs); the quick experiment's two structures and one ablation;
#: predict, tables and figures once (D_S only)
_CAGE_ON = bool(config.compose([], config_dir=REPO / "config")["cage"].get("enabled", False))
#: ... and the survey's plan and rater tables, which read the D_S network's predictions
SURVEY_JOBS = {"survey_plan": 1, "survey_tables": 1}
#: the paper's index (icrcage report): one job, after every other; it runs again whenever any does
PAPER = {"paper": 1}
#: the ICR jobs' MLflow runs, logged at once from their records: one job whenever an ICR job runs
ICR_MLFLOW = {"icr_mlflow": 1}
#: ... and with the physics stage (issue 13) its dataset D_P: the best structure's CV, its
#: ablations and its final network once more; one physics job per object of the feature table
_PHYSICS_ON = bool(config.compose([], config_dir=REPO / "config")["physics"]["enabled"])
_SETS = 1 + _PHYSICS_ON
LEARN_PAPER = {"learn_cv": 14 + _PHYSICS_ON, "learn_ablation": (8 + _CAGE_ON) * _SETS,
               "learn_predict": _SETS, "learn_tables": 1, "learn_figures": 1, **SURVEY_JOBS}
LEARN_QUICK = {"learn_cv": 2 + _PHYSICS_ON, "learn_ablation": _SETS, "learn_predict": _SETS,
               "learn_tables": 1, "learn_figures": 1, **SURVEY_JOBS}


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in (tracking.ENV_URI, tracking.ENV_PARENT, tracking.ENV_ENABLED,
                        tracking.ENV_ARTIFACTS, tracking.ENV_RECORDS,
                        "ICRCAGE_CONFIG_DIR", "SNAKEMAKE_PROFILE")}
    env["PATH"] = f"{BIN}{os.pathsep}{env.get('PATH', '')}"
    return env


def snakemake(*args: str, cwd: Path = REPO, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "snakemake", *args],
        cwd=cwd, env=_env(), capture_output=True, text=True, timeout=timeout,
    )


def icrcage(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    exe = shutil.which("icrcage", path=_env()["PATH"])
    cmd = [exe] if exe else [sys.executable, "-m", "icrcage.cli"]
    return subprocess.run([*cmd, *args], cwd=cwd, env=_env(), capture_output=True, text=True,
                          timeout=120)


def job_counts(output: str) -> dict[str, int]:
    """The "Job stats" table of a dry run: rule -> count (empty when nothing is to be done)."""
    counts: dict[str, int] = {}
    if "Job stats:" not in output:
        return counts
    table = output.split("Job stats:", 1)[1]
    for line in table.splitlines()[3:]:
        m = re.fullmatch(r"(\w+)\s+(\d+)", line.strip())
        if not m:
            break
        if m[1] != "total":
            counts[m[1]] = int(m[2])
    return counts


def dry_run(overrides: str, cwd: Path = REPO) -> dict[str, int]:
    res = snakemake("-n", "--config", f"overrides={overrides}", cwd=cwd)
    assert res.returncode == 0, res.stdout + res.stderr
    return job_counts(res.stdout + res.stderr)


# ---- fast checks --------------------------------------------------------------------------


def test_lint_is_clean():
    res = snakemake("--lint")
    out = res.stdout + res.stderr
    assert res.returncode == 0, out
    assert "Congratulations, your workflow is in a good condition!" in out
    assert "Lints for" not in out


def test_default_profile_is_found():
    res = snakemake("-n", "--config", "overrides=experiment=quick")
    assert "workflow specific profile profiles/default" in res.stdout + res.stderr


def test_paper_dag():
    counts = dry_run("")
    # 13 objects; 3 thetas x 3 variants (cpu-t2 is both the main and a timed variant)
    # the cage stage: every object of the feature table, the known ones and the silhouettes
    from icrcage.grasp2d.stage import object_names as feature_objects

    cage = len(feature_objects(config.compose([], config_dir=REPO / "config")["features"]))
    assert cage > 13
    physics = {"physics": cage, "physics_correlations": 1} if _PHYSICS_ON else {}
    assert counts == {"mesh": 13, "icr": 13 * 3 * 3, **ICR_MLFLOW, "tables": 1, "figures": 13,
                      "features": 1, "cage": cage, **physics, **LEARN_PAPER, **PAPER, "all": 1}


def test_quick_dag_and_sweeps():
    physics = {"physics": 7, "physics_correlations": 1} if _PHYSICS_ON else {}
    assert dry_run("experiment=quick") == {"mesh": 3, "icr": 18, **ICR_MLFLOW, "tables": 1,
                                           "figures": 3, "features": 1, "cage": 5, **physics,
                                           **LEARN_QUICK, **PAPER, "all": 1}
    # without the physics stage: no physics job, no dataset D_P
    assert dry_run("experiment=quick physics.enabled=false") == {
        "mesh": 3, "icr": 18, **ICR_MLFLOW, "tables": 1, "figures": 3, "features": 1, "cage": 5,
        **{**LEARN_QUICK, "learn_cv": 2, "learn_ablation": 1, "learn_predict": 1}, **PAPER,
        "all": 1}
    # a sweep over thetas: one folder per value
    assert dry_run("experiment=quick icr.thetas=[10,15,20,25]")["icr"] == 3 * 4 * 3
    # another main variant adds one per object and theta
    assert dry_run("experiment=quick icr.threads=1 icr.backend=reference "
                   "icr.timing.backends=[cpu-t1]")["icr"] == 3 * 2 * 2


@pytest.mark.parametrize("overrides,message", [
    ("icr.thetas=[10,95]", "icr.thetas.1=95: outside (0, 90) degrees"),
    ("icr.figure_theta=15", "icr.figure_theta=15: must be one of icr.thetas=[10, 20]"),
    ("learn.folds=1", "learn.folds=1: input should be greater than or equal to 2"),
    ("learn.predict.fallback=maybe",
     "learn.predict.fallback='maybe': input should be a valid boolean"),
    ("cage.objects=[teapot]", "cage.objects: teapot not among the known 2D objects"),
    ("features.labels.files=[nope.csv]", "features.labels.files: nope.csv: no such file"),
])
def test_impossible_override_fails_in_one_line(overrides, message):
    """The workflow stops before any job with one `error:` line naming the value, no traceback."""
    res = snakemake("-n", "--config", f"overrides=experiment=quick {overrides}")
    assert res.returncode != 0
    lines = [ln for ln in (res.stdout + res.stderr).splitlines()
             if ln.strip() and not ln.startswith("Using workflow specific profile")]
    assert len(lines) == 1 and lines[0].startswith(f"error: {message}"), lines


def test_cli_help_lists_stages():
    res = icrcage("--help")
    assert res.returncode == 0
    for stage in ("mesh", "icr", "tables", "figures"):
        assert re.search(rf"^\s+{stage}\s", res.stdout, re.M), res.stdout


def test_cli_user_error_is_one_line():
    res = icrcage("mesh", "experiment=nope")
    assert res.returncode == 2
    assert res.stderr.strip() == "error: unknown experiment 'nope' (choose from: paper, quick)"
    res = icrcage("nope")
    assert res.returncode == 2 and res.stderr.startswith("error: unknown stage 'nope'")
    assert "Traceback" not in res.stderr


def test_cli_dispatch_in_process(monkeypatch, capsys):
    from icrcage import cli
    from icrcage.errors import UserError

    calls = []

    class Fake:
        @staticmethod
        def main(argv):
            calls.append(argv)
            if argv[-1] == "bad":
                raise UserError("x.ply: broken")
            return 0

    monkeypatch.setitem(sys.modules, "icrcage.report.cli", Fake)
    assert cli.main(["tables", "--out", "o"]) == 0
    assert cli.main(["figures", "bad"]) == 2
    assert calls == [["tables", "--out", "o"], ["figures", "bad"]]
    assert capsys.readouterr().err.strip().splitlines()[-1] == "error: x.ply: broken"


# ---- end to end ---------------------------------------------------------------------------


# quick_run (tests/conftest.py): the quick experiment, run once per session in a temporary copy.


@pytest.mark.workflow
def test_quick_tables_and_figures(quick_run):
    work, _ = quick_run
    results = work / "results"
    for n in (1, 2):
        with open(results / "tables" / f"table{n}.csv", newline="") as fh:
            rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
        assert rows, f"table{n}.csv has no rows"
        assert (results / "tables" / f"table{n}.md").stat().st_size > 0
    objects = {r["object"] for r in csv.DictReader(
        line for line in open(results / "tables" / "table2.csv") if not line.startswith("#"))}
    assert objects == {"sphere_s", "sphere_m"}
    for obj in ("sphere_s", "sphere_m", "banana"):
        for n in (8, 9):
            png = results / "figures" / f"fig{n}_{obj}.png"
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
        for theta in (10, 20):
            for variant in ("cpu-t2", "cpu-t1", "reference-t1"):
                assert (results / "icr" / obj / f"theta{theta}" / variant / "summary.json").is_file()
    # chapter 4: the 2D feature table, the object files, the dataset sizes and the figures
    import pandas as pd

    table = pd.read_parquet(results / "features" / "features.parquet")
    known = ["circle", "square", "diamond", "hConcaveSmall", "vConcaveSmall", "ring"]
    assert list(dict.fromkeys(table["object"])) == [*known, "horse"]
    assert len(table) == 7 * 4950
    features = ["f_fc", "f_hfc", "f_lm", "f_a", "f_oc", "f_c", "f_is", "f_id"]
    assert set(features + ["kind", "i", "j", "pa_x", "nb_y", "label_D_S"]) <= set(table.columns)
    assert table[features].ge(0).all().all() and table[features].le(1).all().all()
    assert table.loc[table.kind == "unknown", "label_D_S"].isna().all()
    for obj in [*known, "horse"]:
        assert (results / "objects2d" / f"{obj}.json").is_file()
    with open(results / "features" / "datasets.csv", newline="") as fh:
        ds = next(csv.DictReader(fh))
    assert ds["dataset"] == "D_S" and ds["thesis_grasps"] == "18863"
    assert int(ds["grasps"]) == table["label_D_S"].notna().sum()
    assert "Why D_S differs" in (results / "features" / "datasets.md").read_text()
    for name in ("fig13_linear_mobility", "fig14_known_objects", "fig15_unknown_objects",
                 "fig16_ds_histogram", "fig41_ds_grasps", "fig_smoothing",
                 *(f"fig10_{o}" for o in [*known, "horse"])):
        png = results / "figures" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
    assert "features: D_S has" in (results / "logs" / "features" / "features.log").read_text()
    # partial cages (thesis 3.1): a sampled table per cage object (a silhouette among them),
    # f_pc where it was computed (not where a finger starts inside the object)
    for obj in ("circle", "square", "hConcaveSmall", "vConcaveSmall", "horse"):
        cage = pd.read_parquet(results / "cage" / f"{obj}.parquet")
        valid = cage["start_valid"]
        assert len(cage) == 30 and valid.sum() >= 20 and cage["score"][valid].between(0, 1).all()
        rows = table[table.object == obj]
        assert rows["f_pc"].notna().sum() == valid.sum()
        for name in (f"fig2_cage_{obj}", f"fig3_cage_{obj}"):
            png = results / "figures" / f"{name}.png"
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
    assert table.loc[table.object.isin(["diamond", "ring"]), "f_pc"].isna().all()


def _md_tables(text: str) -> list[list[list[str]]]:
    """The Markdown tables of ``text``: rows of cells (header first, separator lines dropped)."""
    tables, current = [], []
    for line in [*text.splitlines(), ""]:
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if not all(re.fullmatch(r":?-+:?", c) for c in cells):
                current.append(cells)
        elif current:
            tables.append(current)
            current = []
    return tables


def _same_cell(shown: str, value: str) -> bool:
    """A Markdown cell shows a CSV value: equal text, or the number rounded to the cell's digits."""
    import math
    from decimal import Decimal, InvalidOperation

    if shown == value:
        return True
    try:
        a, b = Decimal(shown), float(value)
    except (InvalidOperation, ValueError):
        return value in ("", "nan", "NaN") and shown in ("", "nan", "NaN", "n/a")
    if math.isnan(b):
        return a.is_nan()
    return abs(float(a) - b) <= 0.5 * 10.0 ** a.as_tuple().exponent * (1 + 1e-9)


def _markdown_shows_csv(csv_path: Path) -> None:
    """The ``.md`` beside ``csv_path`` shows the CSV: a table whose columns are CSV columns (by name,
    ignoring case and punctuation) with the same rows and values; a comparison's confusion matrix."""
    with open(csv_path, newline="") as fh:
        header, *body = list(csv.reader(line for line in fh if not line.startswith("#")))
    if not body:  # nothing to show (e.g. the survey's tables without rater files)
        return
    tables = _md_tables(csv_path.with_suffix(".md").read_text())
    if csv_path.name.startswith("compare_"):  # long CSV (kind, row, column, value), matrix in the md
        matrix = tables[0]
        want = {(r[3], r[4]): r[5] for r in body if r[2] == "confusion"}
        got = {(row[0], c): v for row in matrix[1:] for c, v in zip(matrix[0][1:], row[1:])}
        assert want and all(_same_cell(got.get(k, "?"), v) for k, v in want.items()), csv_path
        return

    def key(name: str) -> str:
        return re.sub(r"[^a-z0-9]", "", name.lower())

    index = {key(c): k for k, c in enumerate(header)}
    shown = [t for t in tables if all(key(c) in index for c in t[0])]
    assert shown, f"{csv_path.with_suffix('.md')}: no table of the CSV's columns"
    table = shown[0]
    assert len(table[0]) >= min(3, len(header)) and len(table) - 1 == len(body), csv_path
    columns = [index[key(c)] for c in table[0]]
    bad = [(header[c], cell, row[c]) for cells, row in zip(table[1:], body)
           for c, cell in zip(columns, cells) if not _same_cell(cell, row[c])]
    assert not bad, f"{csv_path.with_suffix('.md')}: {bad[:3]}"


def _colours(path: Path) -> dict[str, int]:
    from test_report_figures import colours  # the pixel classes of the figure tests

    return colours(path)


@pytest.mark.workflow
def test_quick_outputs_hold_what_they_should(quick_run):
    """Contents, where the tests above check that a file exists: every ICR summary (its mesh, theta,
    back-end and threads; the same ICRs from every variant, as Table 2 reports them), every
    table's Markdown (the CSV's rows and values), the object files (the contacts of the feature
    table), and the figures (regions and hues drawn, no blank picture)."""
    import json

    import numpy as np
    import pandas as pd
    from matplotlib.image import imread

    from icrcage import cluster

    work, _ = quick_run
    results = work / "results"
    table2 = {(r["object"], r["theta_deg"]): r for r in csv.DictReader(
        line for line in open(results / "tables" / "table2.csv") if not line.startswith("#"))}
    for obj in ("sphere_s", "sphere_m", "banana"):
        triangles = cluster.ply_faces(results / "meshes" / f"{obj}.ply")
        for theta in (10, 20):
            found = {}
            for variant in ("cpu-t2", "cpu-t1", "reference-t1"):
                s = json.loads((results / "icr" / obj / f"theta{theta}" / variant
                                / "summary.json").read_text())
                backend, threads = config.parse_variant(variant)
                assert (s["n_triangles"], s["theta_deg"], s["backend"], s["threads"]) == (
                    triangles, theta, backend, threads), (obj, theta, variant)
                assert s["best"] is not None and s["levels"], (obj, theta, variant)
                found[variant] = {k: s[k] for k in ("levels", "best", "saturated",
                                                    "degenerate_triangles")}
            assert found["cpu-t2"] == found["cpu-t1"] == found["reference-t1"], (obj, theta)
            best, row = found["cpu-t2"]["best"], table2.get((obj, str(theta)))
            if row is not None:  # Table 2: the spheres
                assert (int(row["best_h"]), int(row["best_icr_size_1"]), int(row["best_icr_size_2"]),
                        int(row["triangles"])) == (best["h"], best["n1"], best["n2"], triangles)
    tables = sorted((results / "tables").glob("*.csv")) + [results / "features" / "datasets.csv"]
    assert {"table1.csv", "table2.csv", "table6.csv", "table7.csv", "table11.csv",
            "compare_D_S_vs_P_D_S.csv"} <= {p.name for p in tables}
    for path in tables:
        _markdown_shows_csv(path)
    # the object files: the polygon and the contacts every row of the feature table was built on
    features = pd.read_parquet(results / "features" / "features.parquet")
    for obj, rows in features.groupby("object", sort=False):
        data = json.loads((results / "objects2d" / f"{obj}.json").read_text())
        assert data["name"] == obj and data["kind"] == rows["kind"].iloc[0] and data["area"] > 0
        points = np.asarray(data["contacts"]["points"])
        assert data["contacts"]["n"] == len(points) == 100 and len(data["vertices"]) >= 3
        np.testing.assert_allclose(points[rows["i"]], rows[["pa_x", "pa_y"]], atol=1e-9)
        np.testing.assert_allclose(points[rows["j"]], rows[["pb_x", "pb_y"]], atol=1e-9)
    # the figures: ICR regions red and green, the hues of Figure 9, nothing blank
    for obj in ("sphere_s", "sphere_m", "banana"):
        fig8, fig9 = (_colours(results / "figures" / f"fig{n}_{obj}.png") for n in (8, 9))
        assert fig8["red"] > 50 and fig8["green"] > 50, (obj, fig8)
        assert min(fig9["red"], fig9["green"], fig9["blue"]) > 50, (obj, fig9)
    for png in sorted((results / "figures").glob("*.png")):
        rgb = (imread(png)[..., :3] * 255).astype(np.uint32)
        packed = (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]
        assert rgb.std() > 5 and len(np.unique(packed)) > 8, png  # not blank, not one colour


@pytest.mark.workflow
def test_quick_learn_outputs(quick_run):
    """Learning stage (thesis 4.5): Tables 6, 7, 11 and the comparison, Figures 17, 18 and the
    best grasps of every object, the predictions of every grasp."""
    import pandas as pd

    work, _ = quick_run
    results = work / "results"
    t6 = pd.read_csv(results / "tables" / "table6.csv")
    assert list(t6["network"]) == ["N_t1", "N_t5d"]
    assert t6["correlation_mean"].between(0.5, 1).all() and t6["published_loss"].notna().all()
    t7 = pd.read_csv(results / "tables" / "table7.csv")
    assert list(t7["dataset"]) == ["D_S", "D_P"]  # D_P: the physics labels (issue 13)
    assert t7["published_correlation"].notna().tolist() == [True, False]
    t11 = pd.read_csv(results / "tables" / "table11.csv")
    assert list(t11["feature"]) == ["f_lm", "f_lm"] and t11["change_pct"].notna().all()
    assert list(t11["dataset"]) == ["D_S", "D_P"]
    for name in ("table6", "table7", "table11", "compare_D_S_vs_P_D_S"):
        assert (results / "tables" / f"{name}.md").stat().st_size > 0
    pred = pd.read_parquet(results / "learn" / "predictions" / "D_S.parquet")
    table = pd.read_parquet(results / "features" / "features.parquet")
    assert len(pred) == len(table) and pred["prediction"].between(0, 1).all()
    for name in ("fig17_class_histogram", "fig18_training_loss",
                 *(f"fig_best_grasps_{o}" for o in table["object"].unique())):
        png = results / "figures" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png


@pytest.mark.workflow
def test_quick_physics_outputs(quick_run):
    """Physics labels D_P (issue 13): one table per object of the feature table, consistent
    counts, the labels in the feature table and as a dataset, the correlations and the figures."""
    import pandas as pd

    work, _ = quick_run
    results = work / "results"
    table = pd.read_parquet(results / "features" / "features.parquet")
    objects = list(table["object"].unique())
    assert "horse" in objects and "square" in objects
    tables = []
    for name in objects:
        t = pd.read_parquet(results / "physics" / f"{name}.parquet")
        assert len(t) == 200 and (t["trials"] == 4).all() and (t["i"] < t["j"]).all()
        assert (t["successes"] + t["slipped"] + t["dropped"] + t["lost"] == t["trials"]).all()
        assert (t["blocked"] <= t["slipped"]).all()
        assert np.array_equal(t["label"], t["successes"] / t["trials"])
        shaken = t["successes"] + t["lost"] > 0
        assert t.loc[shaken, "displacement_mean"].notna().all()
        png = results / "figures" / f"fig_physics_{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
        tables.append(t)
    phys = pd.concat(tables)
    assert (phys["label"] > 0).sum() >= 10 and (phys["label"] == 0).sum() >= 100
    # the feature table carries exactly these labels (NaN elsewhere)
    merged = table.merge(phys[["object", "i", "j", "label"]], on=["object", "i", "j"], how="left")
    assert np.array_equal(merged["label_D_P"].to_numpy(), merged["label"].to_numpy(),
                          equal_nan=True)
    sizes = pd.read_csv(results / "features" / "datasets.csv").set_index("dataset")
    assert sizes.loc["D_P", "grasps"] == len(phys)
    # D_P as a dataset: its predictions of every grasp, the comparisons
    pred = pd.read_parquet(results / "learn" / "predictions" / "D_P.parquet")
    assert len(pred) == len(table) and pred["prediction"].between(0, 1).all()
    common = pd.read_csv(results / "tables" / "compare_D_S_vs_D_P.csv")
    n = common.query("kind == 'summary' and column == 'n'")["value"].iloc[0]
    assert n == (table["label_D_S"].notna() & table["label_D_P"].notna()).sum() > 0
    assert (results / "tables" / "compare_D_P_vs_P_D_P.md").stat().st_size > 0
    # Spearman of every feature with D_P, over all objects and per kind
    corr = pd.read_csv(results / "tables" / "physics_correlations.csv")
    assert {"f_fc", "f_is", "f_pc"} <= set(corr["feature"])
    assert set(corr["objects"]) == {"all", "known", "silhouettes"}
    every = corr[(corr["objects"] == "all") & (corr["feature"] == "f_fc")].iloc[0]
    assert every["grasps"] == len(phys) and -1 <= every["rho"] <= 1
    from scipy.stats import spearmanr

    rho = spearmanr(table["f_fc"], table["label_D_P"], nan_policy="omit").statistic
    assert every["rho"] == pytest.approx(rho, abs=1e-12)
    for name in ("fig_dp_correlations", "fig_dp_binned"):
        assert (results / "figures" / f"{name}.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.workflow
def test_quick_mlflow_runs(quick_run):
    work, _ = quick_run
    assert (work / "results" / "mlflow.db").is_file()
    uri = f"sqlite:///{work / 'results' / 'mlflow.db'}"
    c = tracking.client(tracking.normalize_uri(uri))
    exp = c.get_experiment_by_name("icrcage")
    assert exp is not None
    runs = c.search_runs([exp.experiment_id], max_results=1000)
    parents = [r for r in runs if r.data.tags.get("icrcage.stage") == "pipeline"]
    assert len(parents) == 1
    parent = parents[0]
    assert parent.info.status == "FINISHED"
    assert parent.data.tags["icrcage.experiment"] == "quick"
    assert parent.data.params["icr.thetas"] == "[10, 20]"
    assert [a.path for a in c.list_artifacts(parent.info.run_id)] == ["snakemake"]
    children = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == parent.info.run_id]
    assert all(r.info.status == "FINISHED" for r in children)
    stages: dict[str, int] = {}
    for r in children:
        stages[r.data.tags.get("icrcage.stage")] = stages.get(r.data.tags.get("icrcage.stage"), 0) + 1
        assert c.list_artifacts(r.info.run_id), f"{r.info.run_name}: no artifacts"
    assert stages == {"mesh": 3, "icr": 18, "tables": 1, "figures": 3, "features": 1,
                      "cage": 5, "learn": sum(LEARN_QUICK.values()) - sum(SURVEY_JOBS.values()),
                      "survey": sum(SURVEY_JOBS.values()),
                      **({"physics": 7 + 1} if _PHYSICS_ON else {}),  # + correlations
                      **PAPER}, stages
    # learning: one run per CV fold (3) of each cv/ablation job, nested under that job's run
    learn_cv = {r.info.run_id for r in children if r.data.tags.get("icrcage.learn.step")
                in ("cv", "ablation")}
    folds = [r for r in runs if r.data.tags.get("mlflow.parentRunId") in learn_cv]
    assert len(folds) == 3 * len(learn_cv) == 3 * (LEARN_QUICK["learn_cv"]
                                                   + LEARN_QUICK["learn_ablation"])
    for r in folds:
        assert r.info.status == "FINISHED" and r.data.tags["icrcage.stage"] == "learn.fold"
        assert len(c.get_metric_history(r.info.run_id, "train_rmse")) == 20  # one per iteration
        assert [a.path for a in c.list_artifacts(r.info.run_id)] == ["model"]
    assert len(runs) == 1 + len(children) + len(folds), "a stage run is not nested under the parent"


@pytest.mark.workflow
def test_quick_report_lists_the_tables_and_figures(quick_run):
    """`snakemake --report` builds one HTML page with every table and figure and its caption."""
    work, _ = quick_run
    res = snakemake("--report", "results/report.html", "--config", "overrides=experiment=quick",
                    cwd=work)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-4000:]
    page = (work / "results" / "report.html").read_text(errors="replace")
    for name in ("table1.csv", "table2.csv", "features.parquet", "table6.csv", "table7.csv",
                 "fig8_banana.png", "fig2_cage_square.png", "fig18_training_loss.png",
                 "paper.csv"):
        assert name in page, name


@pytest.mark.workflow
def test_quick_rerun_triggers(quick_run):
    """Nothing to redo; a changed key reruns exactly the jobs whose section it touches."""
    work, _ = quick_run
    reads_table = {"physics_correlations": 1} if _PHYSICS_ON else {}
    physics = {"physics": 7, **reads_table} if _PHYSICS_ON else {}
    expected = {
        # nothing to redo
        "": {},
        # figures only: their theta (the ICR results at theta 10 exist already)
        "icr.figure_theta=10": {"figures": 3, **PAPER, "all": 1},
        # figures only: a drawing setting
        "report.figures.dpi=50": {"figures": 3, **PAPER, "all": 1},
        # tables only: a table title
        "report.tables.table1.title=T1": {"tables": 1, **PAPER, "all": 1},
        # timing repeats: the timed ICR runs and what reads them; meshes untouched
        # (the reference variant keeps its own count: icr.timing.repeats_by_variant)
        "icr.timing.repeats=2": {"icr": 12, **ICR_MLFLOW, "tables": 1, "figures": 3, **PAPER,
                                 "all": 1},
        # one more theta: only the new ICR folders, then the tables
        "icr.thetas=[10,20,15]": {"icr": 9, **ICR_MLFLOW, "tables": 1, **PAPER, "all": 1},
        # the 2D feature stage, and the physics labels (mu = tan theta)
        "features.theta_deg=15": {"features": 1, **physics, **LEARN_QUICK, **PAPER, "all": 1},
        # partial cages: a cage setting reruns every cage job and what reads f_pc
        "cage.physics.trials=4": {"cage": 5, "features": 1, **reads_table, **LEARN_QUICK,
                                  **PAPER, "all": 1},
        # learning: training settings rerun every network; a drawing setting only the best grasps
        "learn.train.iterations=30": {**LEARN_QUICK, **PAPER, "all": 1},
        "learn.best_grasps.k=10": {"learn_figures": 1, **PAPER, "all": 1},
        # a fixed object's own config section: that mesh and what reads it (its params changed)
        "mesh.objects.sphere_s.grid=5": {"mesh": 1, "icr": 6, **ICR_MLFLOW, "tables": 1,
                                         "figures": 1, **PAPER, "all": 1},
    }
    if _PHYSICS_ON:
        # physics labels: a model setting reruns every physics job and what reads D_P; the
        # correlations' bins only that step
        expected["physics.trials=2"] = {"features": 1, **physics, **LEARN_QUICK, **PAPER,
                                        "all": 1}
        expected["physics.correlations.bins=5"] = {**reads_table, **PAPER, "all": 1}
    # dry runs only read the workflow copy: two at a time (each is mostly Snakemake's start)
    with ThreadPoolExecutor(max_workers=2) as pool:
        counts = dict(zip(expected, pool.map(
            lambda key: dry_run(f"experiment=quick {key}".strip(), cwd=work), expected)))
    assert counts == expected
    # ... and again when a polygon it reads changes (its content: Snakemake compares checksums
    # of newer inputs; last, as it leaves the copy out of date)
    square = work / "config" / "objects2d" / "square.yaml"
    square.write_text(square.read_text() + "# edited\n")
    assert dry_run("experiment=quick", cwd=work) == {
        "cage": 1, **({"physics": 1} if _PHYSICS_ON else {}), "features": 1, **reads_table,
        **LEARN_QUICK, **PAPER, "all": 1}
