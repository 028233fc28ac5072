"""Config sweeps (docs/sweeps.md): the grammar, the checks, the stage folders, the DAG, one run.

Fast tests call :func:`icrcage.sweep.plan`; the DAG tests dry-run ``snakemake -n`` with a sweep;
the end-to-end test (``workflow`` mark) runs one small sweep in a copy of the quick experiment's
session run (``quick_run``), its meshes, ICR results, tables 1-2 and cages copied into the sweep's
stage folders so that only the swept stages run.
"""

from __future__ import annotations

import copy
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from conftest import copy_workflow, workflow_env
from icrcage import sweep as sweeps
from icrcage.config import value_at
from icrcage.errors import UserError

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config"


def plan(sweep: str, base: str = "experiment=quick", name: str | None = None) -> sweeps.Sweep:
    return sweeps.plan(base.split(), sweep, name, config_dir=CONFIG)


def snakemake(*args: str, cwd: Path = REPO, timeout: float = 600,
              env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "snakemake", *args], cwd=cwd,
                          env=workflow_env(**(env or {})), capture_output=True, text=True,
                          timeout=timeout)


def job_counts(output: str) -> dict[str, int]:
    """Dry run's "Job stats": rule -> count, a point's rules (``sweep_<point>_<rule>``) summed
    under their rule's name."""
    counts: dict[str, int] = {}
    if "Job stats:" not in output:
        return counts
    for line in output.split("Job stats:", 1)[1].splitlines()[3:]:
        m = re.fullmatch(r"(\w+)\s+(\d+)", line.strip())
        if not m:
            break
        if m[1] != "total":
            counts[m[1]] = int(m[2])
    return counts


def by_rule(counts: dict[str, int], points: list[sweeps.Point]) -> dict[str, int]:
    out: dict[str, int] = {}
    for name, n in counts.items():
        for p in points:
            name = name.removeprefix(f"{p.module}_")
        out[name] = out.get(name, 0) + n
    return out


def dry_run(overrides: str, sweep: str, *extra: str, cwd: Path = REPO,
            env: dict[str, str] | None = None) -> str:
    res = snakemake("-n", "--config", f"overrides={overrides}", f"sweep={sweep}", *extra, cwd=cwd,
                    env=env)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    return res.stdout + res.stderr


# ---- the grammar and the checks -------------------------------------------------------------


def test_grid_from_hydra_grammar():
    p = plan("features.theta_deg=10,20 cage.planning.planner=choice(RRT,PRM)")
    assert [pt.name for pt in p.points] == [
        f"theta_deg={t},planner={pl}" for t in (10, 20) for pl in ("RRT", "PRM")]
    assert p.name == "theta_deg-planner" and p.dir == "results/sweeps/theta_deg-planner"
    assert p.points[1].cfg["features"]["theta_deg"] == 10
    assert p.points[1].cfg["cage"]["planning"]["planner"] == "PRM"
    r = plan("learn.train.iterations=range(10,30,10)", name="iters")
    assert [pt.values for pt in r.points] == [{"learn.train.iterations": str(v)} for v in (10, 20)]
    assert r.name == "iters"


@pytest.mark.parametrize("sweep,message", [
    ("features.theta=10,20", "sweep: unknown key 'features.theta' (did you mean: features.theta_deg"),
    ("features.theta_deg=abc,20", "sweep: features.theta_deg=abc: expected a number (the base value is 20.0)"),
    ("cage.planning.planner=1,2", "sweep: cage.planning.planner=1: expected a string"),
    ("features.theta_deg=", "sweep: features.theta_deg=: no values"),
    ("features.theta_deg=range(0)", "sweep: features.theta_deg=range(0): no values"),
    ("features.theta_deg=10,20 features.theta_deg=30", "sweep: features.theta_deg is swept twice"),
    ("features.theta_deg=10,20,10", "sweep: features.theta_deg: 10 listed twice"),
    ("features.theta_deg=shuffle(10,20)", "sweep: features.theta_deg=shuffle(10,20): glob and shuffle"),
    ("features.theta_deg=20,95", "sweep point theta_deg=95: features.theta_deg"),
    ("learn.folds=3,1", "sweep point folds=1: learn.folds=1: "),  # the schema's own reason
])
def test_bad_sweeps(sweep, message):
    with pytest.raises(UserError) as err:
        plan(sweep)
    assert str(err.value).startswith(message), str(err.value)
    assert "\n" not in str(err.value)


def test_bad_sweep_stops_snakemake_in_one_line():
    """(the other bad sweeps go through the same plan() and stop())"""
    res = snakemake("-n", "--config", "overrides=experiment=quick", "sweep=features.theta_deg=20,95")
    lines = [ln for ln in (res.stdout + res.stderr).splitlines()
             if ln.strip() and not ln.startswith("Using workflow specific profile")]
    assert res.returncode != 0 and len(lines) == 1, lines
    assert lines[0].startswith("error: sweep point theta_deg=95: features.theta_deg"), lines


def test_stage_hashes_follow_what_each_stage_reads():
    """A key changes the folders of its stage and of the stages downstream, no other."""
    p = plan("learn.train.iterations=10,20").points[0]
    base = sweeps.stage_hashes(p.cfg)

    def changed(key, value):
        cfg = copy.deepcopy(p.cfg)
        *parents, last = key.split(".")
        node = cfg
        for part in parents:
            node = node[part]
        node[last] = value
        return {s for s, h in sweeps.stage_hashes(cfg).items() if h != base[s]}

    # the feature table and its readers; the physics simulations read the polygons, contacts
    # and friction angle only (their correlations, a stage of their own, read the table)
    # (the paper's index reads every stage: it changes with any of them)
    chapter4 = {"features", "physics_correlations", "learn", "survey", "paper"}
    assert changed("learn.train.iterations", 20) == {"learn", "survey", "paper"}
    assert changed("features.directions", 8) == chapter4
    assert changed("features.bbox", "axis") == chapter4
    assert changed("features.theta_deg", 30.0) == {"physics", *chapter4}
    assert changed("features.contacts.n", 50) == {"cage", "physics", *chapter4}
    assert changed("features.silhouettes.size", 30.0) == {"cage", "physics", *chapter4}  # the horse
    assert changed("cage.planning.planner", "PRM") == {"cage", *chapter4}
    assert changed("physics.trials", 2) == {"physics", *chapter4}
    assert changed("physics.correlations.bins", 5) == {"physics_correlations", "paper"}
    assert changed("mesh.target_faces", 1000) == {"mesh", "icr", "report", "paper"}
    assert changed("icr.timing.repeats", 2) == {"icr", "report", "paper"}
    assert changed("icr.figure_theta", 10) == {"report", "paper"}
    assert changed("cage.objects", ["circle"]) == set()  # only which jobs run
    assert changed("features.out_dir", "elsewhere") == set()  # the folders are not hashed
    assert changed("features.cage_dir", "elsewhere") == set()  # the workflow's wiring (cage's hash)
    assert changed("icr.out_dir", "elsewhere") == set()  # nor the CLIs' own defaults
    assert changed("report.tables_dir", "elsewhere") == changed("report.figures_dir", "x") == set()
    assert changed("report.paper_dir", "elsewhere") == set()
    assert p.hashes == base
    # the folders the stage CLIs write to move with the hash; the plain defaults are the layout
    assert f"++learn.tables_dir={p.folders['learn']}/tables" in p.dir_overrides()
    assert p.replace_prefix()["results/meshes/"] == f"{p.folders['mesh']}/meshes/"
    # the correlations' figures leave the simulations' figures folder for their own stage's
    assert (p.replace_prefix()[f"{p.folders['physics']}/figures/fig_dp_"]
            == f"{p.folders['physics_correlations']}/figures/fig_dp_")


# ---- the DAG -------------------------------------------------------------------------------


def test_learning_sweep_runs_upstream_once():
    """Two points over a learning key: one mesh, ICR, cage and feature job each, the networks
    twice; a plain run's paths are not touched."""
    sweep = "learn.train.iterations=10,20"
    out = dry_run("experiment=quick", sweep)
    counts = job_counts(out)
    first, second = plan(sweep).points
    mine = [{r.removeprefix(f"{p.module}_"): n for r, n in counts.items()
             if r.startswith(f"{p.module}_")} for p in (first, second)]
    # the first point's rules make the shared files, the second point runs its networks only
    assert {"mesh", "icr", "tables", "cage", "features", "learn_cv"} <= set(mine[0]), mine
    assert mine[1] and all(r.startswith(("learn_", "survey_")) or r == "paper"
                           for r in mine[1]), mine
    assert mine[1] == {r: n for r, n in mine[0].items() if r in mine[1]}
    assert counts["sweep_summary"] == 1
    outputs = re.findall(r"^\s+output: (.*)$", out, re.M)
    assert outputs and all(f.startswith("results/sweeps/") for o in outputs for f in o.split(", "))


def test_features_sweep_simulates_physics_once():
    """Two points over a features key the simulations do not read: one physics job per object in
    all, the correlations (which read the feature table) and the feature table once per point."""
    sweep = "features.directions=8,16"
    points = plan(sweep).points
    counts = by_rule(job_counts(dry_run("experiment=quick", sweep)), points)
    from icrcage.physics.settings import object_names

    cfg = points[0].cfg
    assert counts["physics"] == len(object_names(cfg["physics"], cfg["features"])), counts
    assert counts["physics_correlations"] == 2 and counts["features"] == 2, counts
    assert len({p.folders["physics"] for p in points}) == 1


def test_points_get_the_profiles_resources():
    """profiles/slurm's set-resources name rules (icr: runtime 120, learn_predict: 30); a
    point's copy of a rule (``sweep_<point>_icr``) gets them too, not the defaults (60)."""
    from icrcage import cluster

    sweep = "learn.train.iterations=10,20"
    out = dry_run("experiment=quick", sweep, "--profile", "profiles/slurm",
                  env={cluster.ENV_PARTITION: "local"})
    points = plan(sweep).points
    runtimes: dict[str, set[str]] = {}  # base rule -> the runtimes of its copies in the points
    for m in re.finditer(r"^(?:local)?rule (\w+):\n(?:    .*\n)*?    resources: .*runtime=(\d+)",
                         out, re.M):
        runtimes.setdefault(next(iter(by_rule({m[1]: 0}, points))), set()).add(m[2])
    assert runtimes["icr"] == {"120"} and runtimes["learn_predict"] == {"30"}, runtimes
    assert runtimes["mesh"] == {"20"} and runtimes["learn_cv"] == {"60"}, runtimes


# ---- one run ------------------------------------------------------------------------------

#: learning reduced to its minimum (one structure, two folds, a few iterations, no ablation),
#: no physics labels (their simulations are not seeded), no survey
MINIMAL_LEARNING = ("experiment=quick learn.structures=[N_t5d] learn.best=N_t5d learn.folds=2 "
                    "learn.train.generations=1 learn.train.population=4 learn.train.iterations=3 "
                    "learn.ablation.enabled=false physics.enabled=false survey.enabled=false")
FEATURE_SWEEP = "features.directions=8,16"


def seed_upstream(plain: Path, work: Path, point: sweeps.Point,
                  stages=("mesh", "icr", "report", "cage")) -> None:
    """Copy a plain run's results of ``stages`` into the point's stage folders (same config: the
    same files), so that the sweep runs only the stages its keys reach. Copied in DAG order with
    new times: each stage's files are newer than its inputs (the workflow copy's config files)."""
    for stage in stages:
        for folder in sweeps.STAGES[stage].folders:
            rel = (sweeps._relative_to_results(value_at(point.cfg, folder[1:]), folder)
                   if folder.startswith("@") else folder)
            if (plain / "results" / rel).is_dir():
                shutil.copytree(plain / "results" / rel, work / point.folders[stage] / rel,
                                dirs_exist_ok=True, copy_function=shutil.copy)


@pytest.fixture(scope="module")
def feature_sweep(quick_run, tmp_path_factory):
    plain, _ = quick_run
    work = copy_workflow(tmp_path_factory.mktemp("sweep"))
    p = sweeps.plan(MINIMAL_LEARNING.split(), FEATURE_SWEEP, config_dir=work / "config")
    for point in p.points:
        seed_upstream(plain, work, point)
    res = snakemake("--cores", "2", "--config", f"overrides={MINIMAL_LEARNING}",
                    f"sweep={FEATURE_SWEEP}", cwd=work, timeout=900)
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-4000:]
    return plain, work, p, res


@pytest.mark.workflow
def test_feature_sweep_points_and_summary(feature_sweep):
    plain, work, p, res = feature_sweep
    ran = by_rule(dict.fromkeys(re.findall(r"Finished jobid: \d+ \(Rule: (\w+)\)",
                                           res.stdout + res.stderr), 0), p.points)
    assert {"mesh", "icr", "cage", "tables"}.isdisjoint(ran), ran  # seeded: not run again
    summary = pd.read_csv(work / p.dir / "summary.csv")
    assert list(summary["point"]) == ["directions=8", "directions=16"]
    assert list(summary["features.directions"]) == [8, 16]
    for point, (_, row) in zip(p.points, summary.iterrows()):
        t6 = pd.read_csv(work / point.folders["learn"] / "tables" / "table6.csv")
        assert list(t6["network"]) == ["N_t5d"]
        assert row["table6.N_t5d.loss"] == pytest.approx(t6["rmse_scaled_mean"][0], rel=1e-12)
        assert row["table6.N_t5d.correlation"] == pytest.approx(t6["correlation_mean"][0], rel=1e-12)
        t1 = pd.read_csv(work / point.folders["report"] / "tables" / "table1.csv", comment="#")
        assert not math.isnan(row["table1.best_size_mean"]) and len(t1)
        assert (work / p.dir / "points" / point.name / "learn" / "tables" / "table6.csv").is_file()
    assert (work / p.dir / "figures" / "table6.N_t5d.loss.png").read_bytes()[:4] == b"\x89PNG"
    assert "directions=8" in (work / p.dir / "summary.md").read_text()
    # MLflow: one run per point, tagged with the sweep and its value, the headline figures
    from icrcage import tracking

    c = tracking.client(tracking.normalize_uri(f"sqlite:///{work / 'results' / 'mlflow.db'}"))
    runs = c.search_runs([c.get_experiment_by_name("icrcage").experiment_id],
                         "tags.`icrcage.sweep` = 'directions'", max_results=100)
    points = {r.data.tags["icrcage.sweep.point"]: r for r in runs if "icrcage.sweep.point" in r.data.tags}
    assert sorted(points) == ["directions=16", "directions=8"]
    for point, (_, row) in zip(p.points, summary.iterrows()):
        r = points[point.name]
        assert r.data.tags["icrcage.sweep.features.directions"] == point.values["features.directions"]
        assert r.data.metrics["table6.N_t5d.loss"] == pytest.approx(row["table6.N_t5d.loss"])
    parent = [r for r in runs if r.data.tags.get("icrcage.stage") == "pipeline"]
    assert len(parent) == 1 and parent[0].info.run_name == "sweep-directions"
    # every job that ran serves one point (upstream was seeded): its run is under the point's
    for r in points.values():
        assert r.data.tags["mlflow.parentRunId"] == parent[0].info.run_id
        assert r.info.status == "FINISHED"
    stage_runs = [r for r in c.search_runs([parent[0].info.experiment_id], max_results=1000)
                  if r.data.tags.get("icrcage.stage") in ("features", "learn")]
    beneath = {name: {r.data.tags["icrcage.stage"] for r in stage_runs
                      if r.data.tags.get("mlflow.parentRunId") == run.info.run_id}
               for name, run in points.items()}
    assert beneath == {name: {"features", "learn"} for name in points}, beneath


@pytest.mark.workflow
def test_feature_sweep_tables_match_a_plain_run(feature_sweep):
    """N_d changes f_lm and f_a and nothing else; the point at the plain run's N_d (16) is the
    plain run's table."""
    plain, work, p, _ = feature_sweep
    tables = [pd.read_parquet(work / pt.folders["features"] / "features" / "features.parquet")
              for pt in p.points]
    reference = pd.read_parquet(plain / "results" / "features" / "features.parquet")
    assert "label_D_P" not in tables[1] or tables[1]["label_D_P"].isna().all()  # physics off
    pd.testing.assert_frame_equal(tables[1], reference.drop(columns="label_D_P", errors="ignore")
                                  .reindex(columns=tables[1].columns))
    for col in tables[0].columns:
        same = tables[0][col].equals(tables[1][col])
        assert same == (col not in ("f_lm", "f_a")), col


@pytest.mark.workflow
def test_feature_sweep_rerun_and_one_more_value(feature_sweep):
    plain, work, p, _ = feature_sweep
    assert job_counts(dry_run(MINIMAL_LEARNING, FEATURE_SWEEP, cwd=work)) == {}
    wider = "features.directions=8,16,4"
    counts = job_counts(dry_run(MINIMAL_LEARNING, wider, cwd=work))
    new = plan(wider).points[-1].module
    assert f"{new}_features" in counts and f"{new}_learn_cv" in counts, counts
    # only the new point's jobs (its upstream is shared), the summary and `all`
    assert {r for r in counts if not r.startswith(f"{new}_")} == {"sweep_summary", "all"}, counts
    assert not {f"{new}_{r}" for r in ("mesh", "icr", "cage", "physics")} & set(counts)


@pytest.mark.workflow
def test_feature_sweep_report_lists_the_summary(feature_sweep):
    _, work, p, _ = feature_sweep
    res = snakemake("--report", "results/report.html", "--config", f"overrides={MINIMAL_LEARNING}",
                    f"sweep={FEATURE_SWEEP}", cwd=work)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-3000:]
    page = (work / "results" / "report.html").read_text(errors="replace")
    for name in ("summary.csv", "table6.N_t5d.loss.png", "table6.csv"):
        assert name in page, name


# ---- MLflow: a point's stage runs nest under the point's run ------------------------------


def test_stage_runs_nest_under_their_points_run(tmp_path, monkeypatch):
    """The runs the workflow's start opens (icrcage.sweep_tracking), a job of one point, a job
    two points share, and the summary closing the point runs, in a small SQLite store."""
    from icrcage import sweep_summary, sweep_tracking, tracking

    monkeypatch.chdir(tmp_path)
    section = {"enabled": True, "uri": f"sqlite:///{tmp_path / 'mlflow.db'}",
               "artifacts": str(tmp_path / "mlruns"), "experiment": "sweeps"}
    for var in (tracking.ENV_URI, tracking.ENV_PARENT, tracking.ENV_ENABLED):
        monkeypatch.delenv(var, raising=False)
    p = plan("learn.train.iterations=10,20")
    parent = tracking.start_parent_run(section, run_name=f"sweep-{p.name}")
    path = sweep_tracking.start_point_runs(p, parent, section)
    point_runs = sweep_tracking.read_runs(path)["points"]
    monkeypatch.setenv(tracking.ENV_PARENT, parent)
    monkeypatch.setenv(tracking.ENV_SWEEP_RUNS, str(path))
    second = p.points[1]
    jobs = {  # a learning job of the second point (its inputs in a shared folder), a mesh job
        "learn": ["icrcage", "learn", "cv", f"++features.out_dir={second.folders['features']}/features",
                  f"++learn.out_dir={second.folders['learn']}/learn"],
        "mesh": ["icrcage", "mesh", f"{second.folders['mesh']}/meshes/banana.ply"],
    }
    ids = {}
    for stage, argv in jobs.items():
        monkeypatch.setattr(sys, "argv", argv)
        with tracking.stage_run(stage, tracking=section) as run:
            ids[stage] = run.run_id
    c = tracking.client(tracking.normalize_uri(section["uri"]))
    learn, mesh = (c.get_run(ids[s]).data.tags for s in ("learn", "mesh"))
    assert learn["mlflow.parentRunId"] == point_runs[second.name]
    assert mesh["mlflow.parentRunId"] == parent
    assert mesh["icrcage.sweep.points"] == ",".join(pt.name for pt in p.points)
    for pt in p.points:
        run = c.get_run(point_runs[pt.name])
        assert run.data.tags["mlflow.parentRunId"] == parent and run.info.status == "RUNNING"
        assert run.data.tags["icrcage.sweep.point"] == pt.name
        assert run.data.params == pt.values
    table = pd.DataFrame([{"point": pt.name, **pt.values, "table6.N_t1.loss": 0.1 * k}
                          for k, pt in enumerate(p.points)])
    assert sweep_summary.log_points(table, p, section) == [point_runs[pt.name] for pt in p.points]
    for k, pt in enumerate(p.points):
        run = c.get_run(point_runs[pt.name])
        assert run.info.status == "FINISHED"
        assert run.data.metrics["table6.N_t1.loss"] == pytest.approx(0.1 * k)


def test_sweep_command_takes_the_config_names_or_the_flags(capsys):
    """`icrcage sweep plan sweep=... overrides=... sweep_name=...` (Snakemake's --config names)
    lists the same points as the flag form; a word that is neither is one `error:` line, rc 2."""
    from icrcage import cli

    words = ["sweep=learn.folds=3,5", "overrides=experiment=quick", "sweep_name=folds"]
    assert cli.main(["sweep", "plan", *words]) == 0
    by_keys = capsys.readouterr().out
    assert cli.main(["sweep", "plan", "--sweep", "learn.folds=3,5", "--overrides",
                     "experiment=quick", "--name", "folds"]) == 0
    assert capsys.readouterr().out == by_keys
    assert "folds=3" in by_keys and "folds=5" in by_keys
    # a flag wins over its key
    assert cli.main(["sweep", "plan", *words, "--name", "other"]) == 0
    assert "other" in capsys.readouterr().out
    assert cli.main(["sweep", "plan", "sweep=learn.folds=3,5", "learn.folds=4"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: icrcage sweep: 'learn.folds=4'"), err
    assert cli.main(["sweep", "plan", "overrides=experiment=quick"]) == 2
    assert "no sweep given" in capsys.readouterr().err
