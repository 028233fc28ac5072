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
from pathlib import Path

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
LEARN_PAPER = {"learn_cv": 14, "learn_ablation": 8 + _CAGE_ON, "learn_predict": 1,
               "learn_tables": 1, "learn_figures": 1, **SURVEY_JOBS}
LEARN_QUICK = {"learn_cv": 2, "learn_ablation": 1, "learn_predict": 1, "learn_tables": 1,
               "learn_figures": 1, **SURVEY_JOBS}


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in (tracking.ENV_URI, tracking.ENV_PARENT, tracking.ENV_ENABLED,
                        tracking.ENV_ARTIFACTS,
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
    assert counts == {"mesh": 13, "icr": 13 * 3 * 3, "tables": 1, "figures": 13, "features": 1,
                      "cage": cage, **LEARN_PAPER, "all": 1}


def test_quick_dag_and_sweeps():
    assert dry_run("experiment=quick") == {"mesh": 3, "icr": 18, "tables": 1, "figures": 3,
                                           "features": 1, "cage": 5, **LEARN_QUICK, "all": 1}
    # a sweep over thetas: one folder per value
    assert dry_run("experiment=quick icr.thetas=[10,15,20,25]")["icr"] == 3 * 4 * 3
    # another main variant adds one per object and theta
    assert dry_run("experiment=quick icr.threads=1 icr.backend=reference "
                   "icr.timing.backends=[cpu-t1]")["icr"] == 3 * 2 * 2


@pytest.mark.parametrize("overrides,message", [
    ("icr.thetas=[10,95]", "icr.thetas: theta=95 is outside (0, 90) degrees"),
    ("icr.figure_theta=15", "icr.figure_theta=15: must be one of icr.thetas=[10, 20]"),
    ("learn.folds=1", "learn.folds=1: must be an integer >= 2"),
    ("learn.predict.fallback=maybe", "learn.predict.fallback='maybe': expected true or false"),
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
    assert list(t7["dataset"]) == ["D_S"] and t7["published_correlation"].notna().all()
    t11 = pd.read_csv(results / "tables" / "table11.csv")
    assert list(t11["feature"]) == ["f_lm"] and t11["change_pct"].notna().all()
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
                      "cage": 4, "learn": sum(LEARN_QUICK.values()) - sum(SURVEY_JOBS.values()),
                      "survey": sum(SURVEY_JOBS.values())}, stages
    # learning: one run per CV fold (3) of each cv/ablation job, nested under that job's run
    learn_cv = {r.info.run_id for r in children if r.data.tags.get("icrcage.learn.step")
                in ("cv", "ablation")}
    folds = [r for r in runs if r.data.tags.get("mlflow.parentRunId") in learn_cv]
    assert len(folds) == 3 * len(learn_cv) == 3 * 3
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
                 "fig8_banana.png", "fig2_cage_square.png", "fig18_training_loss.png"):
        assert name in page, name


@pytest.mark.workflow
def test_quick_rerun_triggers(quick_run):
    """Nothing to redo; a changed key reruns exactly the jobs whose section it touches."""
    work, _ = quick_run
    assert dry_run("experiment=quick", cwd=work) == {}
    # figures only: their theta (the ICR results at theta 10 exist already)
    assert dry_run("experiment=quick icr.figure_theta=10", cwd=work) == {"figures": 3, "all": 1}
    # figures only: a drawing setting
    assert dry_run("experiment=quick report.figures.dpi=50", cwd=work) == {"figures": 3, "all": 1}
    # tables only: a table title
    assert dry_run("experiment=quick report.tables.table1.title=T1", cwd=work) == {
        "tables": 1, "all": 1}
    # timing repeats: the timed ICR runs and what reads them; meshes untouched
    # (the reference variant keeps its own count: icr.timing.repeats_by_variant)
    counts = dry_run("experiment=quick icr.timing.repeats=2", cwd=work)
    assert counts == {"icr": 12, "tables": 1, "figures": 3, "all": 1}
    # one more theta: only the new ICR folders, then the tables
    assert dry_run("experiment=quick icr.thetas=[10,20,15]", cwd=work) == {
        "icr": 9, "tables": 1, "all": 1}
    # the 2D feature stage only
    assert dry_run("experiment=quick features.theta_deg=15", cwd=work) == {
        "features": 1, **LEARN_QUICK, "all": 1}
    # partial cages: a cage setting reruns every cage job and what reads f_pc
    assert dry_run("experiment=quick cage.physics.trials=4", cwd=work) == {
        "cage": 4, "features": 1, **LEARN_QUICK, "all": 1}
    # learning: training settings rerun every network; a drawing setting only the best grasps
    assert dry_run("experiment=quick learn.train.iterations=30", cwd=work) == {**LEARN_QUICK, "all": 1}
    assert dry_run("experiment=quick learn.best_grasps.k=10", cwd=work) == {
        "learn_figures": 1, "all": 1}
    # a fixed object's own config section: that mesh and what reads it (its params changed)
    assert dry_run("experiment=quick mesh.objects.sphere_s.radius=2.0", cwd=work) == {
        "mesh": 1, "icr": 6, "tables": 1, "figures": 1, "all": 1}
    # ... and again when a polygon it reads changes (its content: Snakemake compares checksums
    # of newer inputs; last, as it leaves the copy out of date)
    square = work / "config" / "objects2d" / "square.yaml"
    square.write_text(square.read_text() + "# edited\n")
    assert dry_run("experiment=quick", cwd=work) == {"cage": 1, "features": 1, **LEARN_QUICK,
                                                     "all": 1}
