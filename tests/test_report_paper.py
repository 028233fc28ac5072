"""The paper's index (``icrcage report``, :mod:`icrcage.report.paper`): its registry names files
the workflow really makes, its statuses on small results folders, the published-vs-regenerated
comparison from the package data, the one-line errors and the CLI."""

from __future__ import annotations

import fnmatch
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.stats import spearmanr

from icrcage import cli, schemas
from icrcage.errors import UserError
from icrcage.report import paper
from icrcage.report.published import published_table
from icrcage.report.tables import make_tables
from test_report_tables import write_summary

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def no_tracking(monkeypatch):
    """No MLflow runs: these tests are about the files the index reads and writes."""
    monkeypatch.setenv("ICRCAGE_TRACKING", "0")


@pytest.fixture(scope="module")
def tree():
    return schemas.compose(["experiment=quick"])


def item(name: str) -> paper.PaperItem:
    return next(i for i in paper.PAPER if i.item == name)


def row(frame: pd.DataFrame, name: str) -> pd.Series:
    return frame.set_index("item").loc[name]


def place(root: Path, tree: dict, name: str, *files: str) -> list[Path]:
    """Write empty files ``files`` (default: the item's own names) into the item's folder."""
    it = item(name)
    folder = paper.item_folder(tree, it, root)
    folder.mkdir(parents=True, exist_ok=True)
    out = [folder / f for f in (files or it.files)]
    for path in out:
        path.write_bytes(b"")
    return out


# ---- the registry against the workflow ------------------------------------------------------


@pytest.fixture(scope="module")
def dry_run() -> str:
    """The quick experiment's whole DAG, every job printed (``snakemake -n --forceall -p``)."""
    res = subprocess.run([sys.executable, "-m", "snakemake", "-n", "--forceall", "-p", "--config",
                          "overrides=experiment=quick"], cwd=REPO, capture_output=True,
                         text=True, timeout=600)
    out = res.stdout + res.stderr
    assert res.returncode == 0, out[-3000:]
    return out


@pytest.fixture(scope="module")
def dag_files(dry_run) -> list[str]:
    """Every file the quick experiment's DAG makes."""
    files = [f for line in re.findall(r"^\s+output: (.*)$", dry_run, re.M)
             for f in line.split(", ")]
    assert files
    return files


def test_registry_names_files_the_workflow_makes(tree, dag_files):
    """Each item whose stage runs in the quick experiment matches a file of the DAG (the rater
    items: none without rater files), and the paper rule writes paper.csv and paper.md."""
    made = set(dag_files)
    for it in paper.PAPER:
        if it.raters and not tree["survey"]["raters"]:
            continue
        folder = paper.item_folder(tree, it)
        for pattern in it.files:
            hits = [f for f in made if Path(f).parent == folder
                    and fnmatch.fnmatch(Path(f).name, pattern)
                    and not any(fnmatch.fnmatch(Path(f).name, x) for x in it.exclude)]
            assert hits, f"{it.item}: no file {folder}/{pattern} in the DAG"
    assert {f"{tree['report']['paper_dir']}/paper.{e}" for e in ("csv", "md")} <= made


def test_every_numbered_thesis_file_is_in_the_registry(tree, dag_files):
    """A file named like a thesis table or figure (``table<n>``, ``fig<n>_``) that the DAG makes
    belongs to an item of the registry."""
    numbered = [f for f in dag_files if re.match(r"(table|fig)\d+[._]", Path(f).name)]
    assert numbered
    for f in numbered:
        owners = [it for it in paper.PAPER if paper.item_folder(tree, it) == Path(f).parent
                  and any(fnmatch.fnmatch(Path(f).name, p) for p in it.files)]
        assert owners, f"{f}: no item of icrcage.report.paper.PAPER"


def test_paper_rule_reads_every_stage_and_names_the_folders(tree, dry_run):
    """The paper rule waits for every other table and figure `rule all` asks for (not for the
    logs' files) and passes the folders and switches the index reads."""
    job = re.search(r"^rule paper:\n((?:    .*\n)+)Shell command: (.*)$", dry_run, re.M)
    assert job, dry_run[-3000:]
    inputs = set(re.search(r"^    input: (.*)$", job[1], re.M)[1].split(", "))
    final = re.search(r"^rule all:\n    input: (.*)$", dry_run, re.M)[1].split(", ")
    waits = {f for f in set(final) - inputs if not f.startswith("results/logs/")}
    assert waits == {f"{tree['report']['paper_dir']}/paper.{e}" for e in ("csv", "md")}
    command = job[2]
    assert command.startswith("icrcage report ++report.paper_dir=results/report ")
    assert "++learn.tables_dir=results/tables" in command and "survey.raters=[]" in command


# ---- statuses ---------------------------------------------------------------------------


def test_statuses_on_a_small_results_folder(tree, tmp_path):
    root = tmp_path / "results"
    place(root, tree, "Figure 13")
    place(root, tree, "Table 6", "table6.md")  # the CSV missing
    frame = paper.paper_index(tree, root)
    assert list(frame.columns) == paper.COLUMNS and len(frame) == len(paper.PAPER)
    assert set(frame["status"]) <= set(paper.STATUSES)
    fig13 = row(frame, "Figure 13")
    assert fig13["status"] == paper.NO_PUBLISHED
    assert fig13["files"] == str(root / "figures" / "fig13_linear_mobility.png")
    t6 = row(frame, "Table 6")
    assert t6["status"] == paper.NOT_MADE and "table6.csv" in t6["note"]
    assert "table6.md" not in t6["note"]
    assert row(frame, "Table 1")["status"] == paper.NOT_MADE
    # the quick experiment has no rater files: the survey's tables wait for them
    for name in ("Tables 3-5", "Tables 8-10", "Figure 17 (raters)"):
        assert row(frame, name)["status"] == paper.WAITING, name


def test_a_disabled_stage_is_not_made_even_with_old_files(tmp_path):
    tree = schemas.compose(["experiment=quick", "cage.enabled=false"])
    root = tmp_path / "results"
    place(root, tree, "Figure 2", "fig2_cage_square.png")  # left by an earlier run
    frame = paper.paper_index(tree, root)
    assert row(frame, "Figure 2")["status"] == paper.NOT_MADE
    assert row(frame, "Figure 2")["note"] == "stage disabled: cage.enabled=false"


def test_survey_items_with_rater_files(tmp_path):
    """With rater files the survey's tables are looked for: Tables 8-10 are the files against
    the predictions, Tables 3-5 the others."""
    raters = tmp_path / "D_a.csv"
    raters.write_text("object,i,j,label\n")
    tree = schemas.compose(["experiment=quick", f"survey.raters=[{raters}]"])
    root = tmp_path / "results"
    place(root, tree, "Tables 3-5", "survey_agreement.csv", "survey_compare_D_a_vs_D_b.csv",
          "survey_compare_D_a_vs_P_D_S.csv")
    frame = paper.paper_index(tree, root)
    three = row(frame, "Tables 3-5")
    assert three["status"] == paper.NO_PUBLISHED
    assert "vs_P_" not in three["files"] and "survey_compare_D_a_vs_D_b.csv" in three["files"]
    assert row(frame, "Tables 8-10")["files"].endswith("survey_compare_D_a_vs_P_D_S.csv")
    assert row(frame, "Figure 17 (raters)")["status"] == paper.NOT_MADE


# ---- published against regenerated ------------------------------------------------------------


def test_table6_and_table11_beside_the_package_data(tree, tmp_path):
    root = tmp_path / "results"
    tables = paper.item_folder(tree, item("Table 6"), root)
    tables.mkdir(parents=True)
    pub6 = published_table("table6")
    rng = np.random.default_rng(0)
    ours = pub6[["network"]].assign(rmse_scaled_mean=pub6["loss"] + rng.normal(0, 0.02, len(pub6)),
                                    correlation_mean=pub6["correlation"][::-1].to_numpy())
    ours = pd.concat([ours, pd.DataFrame({"network": ["N_new"], "rmse_scaled_mean": [0.1],
                                          "correlation_mean": [0.9]})])  # not published
    ours.to_csv(tables / "table6.csv", index=False)
    (tables / "table6.md").write_text("")
    pub11 = published_table("table11")
    long = pub11.melt(id_vars=["dataset"], var_name="feature", value_name="published")
    long["dataset"] = long["dataset"].str.upper()  # D_S as the learning stage names it
    long["change_pct"] = -long["published"]
    long.loc[0, "change_pct"] = np.nan  # a skipped ablation
    long.drop(columns="published").to_csv(tables / "table11.csv", index=False)
    (tables / "table11.md").write_text("")

    frame = paper.paper_index(tree, root)
    t6 = row(frame, "Table 6")
    assert t6["status"] == paper.REGENERATED and t6["published"] == "table6"
    assert t6["rows_compared"] == len(pub6) and t6["cells_compared"] == 2 * len(pub6)
    assert t6["spearman"] == pytest.approx(spearmanr(ours["rmse_scaled_mean"][:len(pub6)],
                                                     pub6["loss"]).statistic)
    rho_corr = spearmanr(pub6["correlation"][::-1], pub6["correlation"]).statistic
    assert f"Spearman {rho_corr:.2f}" in t6["headline"]
    t11 = row(frame, "Table 11")
    assert t11["rows_compared"] == len(long) and t11["cells_compared"] == len(long) - 1
    assert t11["spearman"] == pytest.approx(-1.0)


def test_table1_from_real_summaries(tree, tmp_path):
    """Table 1 as ``icrcage tables`` writes it, beside the published rows: our banana is printed
    beside the thesis's Banana (report.analogues); counts compare exactly."""
    summaries = tmp_path / "icr"
    root = tmp_path / "results"
    pub = published_table("table1")
    banana = pub[(pub["object"] == "Banana") & (pub["theta_deg"] == 20)].iloc[0]
    write_summary(summaries, "banana", 20, "reference-t1", n_tri=int(banana["triangles"]),
                  h=int(banana["best_h"]))
    make_tables(summaries, root / "tables", tree["report"])
    frame = paper.paper_index(tree, root)
    t1 = row(frame, "Table 1")
    assert t1["status"] == paper.REGENERATED and t1["rows_compared"] == 1
    assert "triangles ~ published triangles: n=1, 1 equal" in t1["headline"]
    assert "best_h ~ published best_h: n=1, 1 equal" in t1["headline"]
    assert pd.isna(t1["spearman"])  # one row: no rank correlation
    assert row(frame, "Table 2")["rows_compared"] == 0


def test_compare_names_a_missing_column():
    spec = item("Table 6").comparison
    with pytest.raises(UserError, match="table6: the regenerated table has no column "
                                        "correlation_mean"):
        paper.compare(pd.DataFrame({"network": ["N_t1"], "rmse_scaled_mean": [0.2]}), spec)


# ---- errors and the CLI --------------------------------------------------------------------


def test_bad_results_folder_is_one_line(tmp_path, capsys, no_tracking):
    assert cli.main(["report", f"results={tmp_path / 'nothing'}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert [ln for ln in err if ln.startswith("error: ")] == [
        f"error: results={tmp_path / 'nothing'}: no such folder"]
    (tmp_path / "empty").mkdir()
    assert cli.main(["report", f"results={tmp_path / 'empty'}"]) == 2
    [line] = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("error: ")]
    assert "none of the stages' folders exists" in line


def test_cli_writes_the_index(tree, tmp_path, capsys, no_tracking):
    root = tmp_path / "results"
    place(root, tree, "Figure 14")
    assert cli.main(["report", f"results={root}", "experiment=quick", "-q"]) == 0
    written = pd.read_csv(root / "report" / "paper.csv", keep_default_na=False)
    expected = paper.paper_index(tree, root)
    assert list(written["item"]) == list(expected["item"])
    assert list(written["status"]) == list(expected["status"])
    md = (root / "report" / "paper.md").read_text()
    assert md.startswith("# ") and "| Figure 14 " in md
    assert f"1 {paper.NO_PUBLISHED}" in md
    # report.paper_dir: elsewhere
    assert cli.main(["report", f"results={root}", "experiment=quick",
                     f"report.paper_dir={tmp_path / 'out'}", "-q"]) == 0
    assert (tmp_path / "out" / "paper.csv").read_bytes() == (root / "report" / "paper.csv").read_bytes()
