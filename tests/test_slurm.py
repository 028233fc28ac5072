"""The workflow on a real Slurm: profiles/slurm/ and scripts/slurm-local.sh, end to end.

Marked ``slurm`` (select with ``-m slurm``, leave out with ``-m "not slurm"``): the module starts a
single-node Slurm on this machine (``scripts/slurm-local.sh up``: Debian's slurm-wlm + munge, needs
root and apt), runs the quick experiment with ``--profile profiles/slurm`` in a temporary copy of the
workflow, and takes Slurm down again. Without root, when the packages cannot be installed, or when
the machine runs a Slurm of its own, these tests are skipped with the reason (``-rs`` is in this
project's pytest options).

What they prove:

* the regenerated tables equal those of the local run (``quick_run`` of tests/conftest.py), every
  column but the timings;
* every job but the local aggregation (the tables) went through Slurm: each one is in the
  executor's "submitted with SLURM jobid" lines, has its Slurm log under
  ``.snakemake/slurm_logs/rule_<rule>/<wildcards>/<jobid>.log`` written by the job-step executor,
  is listed COMPLETED by ``squeue`` under this run's job name, and its MLflow stage run, nested
  under the pipeline's parent run, carries that Slurm job id (``slurm.job_id``, from the job's
  ``SLURM_JOB_ID``);
* a partition that does not exist stops the run before any submission, with one line.

The unmarked tests need no Slurm: the profile's per-rule resources (dry run), the one-line stop when
the Slurm commands are not on PATH, and the partition check against a fake ``sinfo``.
"""

from __future__ import annotations

import csv
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import REPO, copy_workflow, workflow_env

from icrcage import cluster, tracking

SCRIPT = REPO / "scripts" / "slurm-local.sh"
PARTITION = "local"
QUICK = "overrides=experiment=quick"
#: the quick DAG: jobs submitted to Slurm per rule (tables: localrules; all: no command)
#: jobs of the quick experiment submitted to Slurm, by rule ...
REMOTE_JOBS = {"mesh": 3, "icr": 18, "figures": 3, "features": 1, "cage": 5, "physics": 7,
               "learn_cv": 3, "learn_ablation": 2, "learn_predict": 2, "learn_figures": 1}
#: ... and their MLflow stage runs, by stage (every learn_* job is a "learn" run)
REMOTE_RUNS = {"mesh": 3, "icr": 18, "figures": 3, "features": 1, "cage": 5, "physics": 7,
               "learn": 8}
LOCAL_RULES = {"tables", "learn_tables", "physics_correlations", "survey_plan", "survey_tables",
               "paper", "icr_mlflow"}
SLURM_COMMANDS = ("sbatch", "squeue", "sinfo", "scancel", "scontrol", "sacct", "srun", "salloc",
                  "sacctmgr", "sshare", "sstat", "sprio", "sview", "strigger", "sattach", "sbcast",
                  "sreport", "sdiag", "scrontab", "sh5util")
SUBMITTED = re.compile(
    r"Job (?P<job>\d+) has been submitted with SLURM jobid (?P<slurm>\d+) \(log: (?P<log>[^)]+)\)")


def snakemake(*args: str, cwd: Path, env: dict[str, str] | None = None,
              timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "snakemake", *args], cwd=cwd,
                          env=env or workflow_env(), capture_output=True, text=True,
                          timeout=timeout)


def slurm_env(**extra: str) -> dict[str, str]:
    return workflow_env(**{cluster.ENV_PARTITION: PARTITION, **extra})


def read_table(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(line for line in fh if not line.startswith("#")))


def is_timing(column: str) -> bool:
    """Measured times and what is computed from them (a unit ``s`` or ``ms`` among the name's
    words: ``reference_ms``, ``fit_s_mean``; speed-ups); the published ones are data."""
    if column.startswith("published_"):
        return False
    return bool({"s", "ms"} & set(column.split("_"))) or column.startswith("speedup")


#: one comparison in a paper.csv headline: "<ours> ~ published <theirs>: n=4, 4 equal, Spearman 0.60"
_PAIR = re.compile(r"^(?P<ours>\S+) ~ published (?P<theirs>\S+): (?P<rest>.*)$")


def without_timings(row: dict[str, str]) -> dict[str, str]:
    """A paper.csv row with what is computed from measured times set aside: the Spearman of a
    pair whose regenerated column is a timing (``reference_ms ~ published cpu_ms``), and the
    ``spearman`` column when the row's first pair is one; counts and exact matches stay."""
    row = dict(row)
    words = row["headline"].split("; ")
    first_timed = False
    for i, word in enumerate(words):
        m = _PAIR.match(word)
        if m and is_timing(m["ours"]):
            words[i] = re.sub(r", Spearman -?[0-9.]+$", "", word)
            first_timed = first_timed or not any(_PAIR.match(w) for w in words[:i])
    row["headline"] = "; ".join(words)
    if first_timed:
        row["spearman"] = ""
    return row


def jobs_by_rule(output: str) -> dict[str, str]:
    """Snakemake job id -> rule name, from the "rule <name>: ... jobid: <n>" blocks of a run."""
    out = {}
    for m in re.finditer(r"^(local)?rule (\w+):\n(?:    .*\n)*?    jobid: (\d+)$", output, re.M):
        out[m[3]] = m[2]
    return out


def shadow_path_without_slurm(folder: Path) -> str:
    """A PATH with this venv and links to every command of the current PATH but Slurm's."""
    folder.mkdir(parents=True, exist_ok=True)
    for d in os.environ.get("PATH", "").split(os.pathsep):
        if not d or not Path(d).is_dir():
            continue
        for entry in Path(d).iterdir():
            if entry.name in SLURM_COMMANDS or (folder / entry.name).exists():
                continue
            try:
                (folder / entry.name).symlink_to(entry)
            except OSError:
                continue
    return f"{Path(sys.executable).parent}{os.pathsep}{folder}"


def error_lines(output: str, prefix: str = "slurm:") -> list[str]:
    return [line for line in output.splitlines() if line.startswith(prefix)]


# ---- without Slurm ----------------------------------------------------------------------------


def test_profile_resources_dry_run(tmp_path):
    """The profile's resources land on the jobs: partition from the environment, short runtimes for
    the light rules, icr's memory deferred to its mesh (triangle count), no GPU for cpu variants."""
    work = copy_workflow(tmp_path)
    res = snakemake("-n", "--profile", "profiles/slurm", "--config", QUICK, cwd=work,
                    env=slurm_env())
    out = res.stdout + res.stderr
    assert res.returncode == 0, out
    resources: dict[str, set[str]] = {}
    for m in re.finditer(r"^rule (\w+):\n(?:    .*\n)*?    resources: (.*)$", out, re.M):
        resources.setdefault(m[1], set()).add(m[2])
    resources.pop("all", None)
    assert set(resources) == {*REMOTE_JOBS, *LOCAL_RULES}
    for rule, values in resources.items():
        for r in values:
            assert f"slurm_partition={PARTITION}" in r, (rule, r)
    runtimes = {rule: {re.search(r"runtime=(\d+)", r)[1] for r in v} for rule, v in resources.items()}
    assert runtimes == {"mesh": {"20"}, "icr": {"120"}, "figures": {"10"}, "features": {"30"},
                        "tables": {"60"}, "cage": {"30"}, "physics": {"30"}, "learn_cv": {"60"},
                        "learn_ablation": {"60"}, "learn_predict": {"30"}, "learn_tables": {"60"},
                        "learn_figures": {"15"}, "physics_correlations": {"60"},
                        "survey_plan": {"60"}, "survey_tables": {"60"}, "icr_mlflow": {"60"},
                        "paper": {"60"}}
    for r in resources["icr"]:
        assert "mem_mb=<TBD>" in r and "gpu=0" in r, r
    # a cuda variant asks for one GPU, of the model named by $ICRCAGE_GPU_MODEL
    res = snakemake("-n", "--profile", "profiles/slurm", "--config",
                    f"{QUICK} icr.timing.backends=[cpu-t1,cuda-t1]", cwd=work,
                    env=slurm_env(**{cluster.ENV_GPU_MODEL: "a100"}))
    out = res.stdout + res.stderr
    assert res.returncode == 0, out
    gpus: dict[str, set[str]] = {}
    for m in re.finditer(r"^rule icr:\n(?:    .*\n)*?    wildcards: .*variant=(\S+)\n"
                         r"(?:    .*\n)*?    resources: .*(gpu=\d+, gpu_model=[^,\s]*)", out, re.M):
        gpus.setdefault(m[1], set()).add(m[2])
    assert gpus == {"cpu-t2": {"gpu=0, gpu_model="}, "cpu-t1": {"gpu=0, gpu_model="},
                    "cuda-t1": {"gpu=1, gpu_model=a100"}}, gpus


def test_icr_resources_follow_the_mesh_and_variant(tmp_path):
    from icrcage.mesh.io import write_ply
    from icrcage.mesh.primitives import ico_sphere

    v, f = ico_sphere(3)
    write_ply(tmp_path / "s.ply", v, f)
    assert cluster.ply_faces(tmp_path / "s.ply") == len(f)
    small, large = cluster.icr_mem_mb(2_000), cluster.icr_mem_mb(100_000)
    assert cluster.ICR_BASE_MB < small < 2_000 < large
    assert large >= cluster.ICR_PAIR_MATRICES * 100_000**2 / 8 / 2**20
    assert cluster.is_gpu_variant("cuda-t1") and not cluster.is_gpu_variant("cpu-t2")
    assert not cluster.is_gpu_variant("auto-t1")
    # auto asks for a GPU only where a GPU partition is configured; cuda always; cpu never
    assert [cluster.icr_gpus(v) for v in ("cuda-t1", "auto-t2", "cpu-t2")] == [1, 0, 0]
    assert [cluster.icr_gpus(v, "gpu") for v in ("cuda-t1", "auto-t2", "cpu-t2")] == [1, 1, 0]


def test_auto_backend_asks_for_a_gpu_on_a_gpu_partition(tmp_path):
    """icr.backend=auto: with $ICRCAGE_GPU_PARTITION the auto variant asks for one GPU (of
    $ICRCAGE_GPU_MODEL) and every ICR job goes to that partition; without it, no GPU and the
    profile's partition (dry runs of the quick experiment through the Slurm profile)."""
    work = copy_workflow(tmp_path)
    pattern = re.compile(r"^rule icr:\n(?:    .*\n)*?    wildcards: .*variant=(\S+)\n"
                         r"(?:    .*\n)*?    resources: (.*)$", re.M)

    def icr_resources(**env):
        res = snakemake("-n", "--profile", "profiles/slurm", "--config",
                        f"{QUICK} icr.backend=auto", cwd=work, env=slurm_env(**env))
        out = res.stdout + res.stderr
        assert res.returncode == 0, out
        found: dict[str, set[tuple[str, str, str]]] = {}
        for m in pattern.finditer(out):
            r = dict(kv.split("=", 1) for kv in m[2].split(", "))
            found.setdefault(m[1], set()).add((r["slurm_partition"], r["gpu"], r["gpu_model"]))
        return found

    assert icr_resources() == {v: {(PARTITION, "0", "")}
                               for v in ("auto-t2", "reference-t1", "cpu-t1", "cpu-t2")}
    assert icr_resources(**{cluster.ENV_GPU_PARTITION: "gpu", cluster.ENV_GPU_MODEL: "h100"}) == {
        "auto-t2": {("gpu", "1", "h100")}, "reference-t1": {("gpu", "0", "")},
        "cpu-t1": {("gpu", "0", "")}, "cpu-t2": {("gpu", "0", "")}}
    with pytest.raises(FileNotFoundError):
        cluster.ply_faces(tmp_path / "missing.ply")


def test_no_slurm_on_path_is_one_line(tmp_path):
    work = copy_workflow(tmp_path / "wf")
    env = slurm_env(PATH=shadow_path_without_slurm(tmp_path / "bin"))
    # a hang would be a TimeoutExpired here, i.e. a failure
    res = snakemake("--profile", "profiles/slurm", "--config", QUICK, cwd=work, env=env,
                    timeout=180)
    out = res.stdout + res.stderr
    assert res.returncode != 0, out
    lines = error_lines(out)
    assert len(lines) == 1 and "not found on PATH" in lines[0] and "sbatch" in lines[0], out
    assert "submitted with SLURM jobid" not in out
    assert not (work / "results" / "meshes").exists()


def _fake_slurm(folder: Path) -> Path:
    """sinfo answers one partition 'local' (default); sbatch records that it was called."""
    folder.mkdir()
    calls = folder / "sbatch.calls"
    scripts = {
        "sinfo": "#!/bin/sh\necho 'local*'\n",
        "sbatch": f"#!/bin/sh\necho \"$@\" >> {calls}\necho 'sbatch: error: fake' >&2\nexit 1\n",
        "squeue": "#!/bin/sh\nexit 0\n",
        "scancel": "#!/bin/sh\nexit 0\n",
        "scontrol": "#!/bin/sh\nexit 1\n",
    }
    for name, text in scripts.items():
        (folder / name).write_text(text)
        (folder / name).chmod(0o755)
    return calls


def test_unknown_partition_is_one_line_before_any_submission(tmp_path):
    calls = _fake_slurm(tmp_path / "fake")
    work = copy_workflow(tmp_path / "wf")
    env = slurm_env(**{cluster.ENV_PARTITION: "nope"})
    env["PATH"] = f"{tmp_path / 'fake'}{os.pathsep}{env['PATH']}"
    res = snakemake("--profile", "profiles/slurm", "--config", QUICK, cwd=work, env=env,
                    timeout=180)
    out = res.stdout + res.stderr
    assert res.returncode != 0, out
    lines = error_lines(out)
    assert lines == ["slurm: partition 'nope' does not exist (sinfo lists: local*); set "
                     f"{cluster.ENV_PARTITION} or slurm_partition in the profile"], out
    assert not calls.exists(), "sbatch was called"
    # the partition variable unset: the profile's placeholder is named
    env.pop(cluster.ENV_PARTITION)
    res = snakemake("--profile", "profiles/slurm", "--config", QUICK, cwd=work, env=env,
                    timeout=180)
    out = res.stdout + res.stderr
    assert res.returncode != 0
    lines = error_lines(out)
    assert len(lines) == 1 and f"set {cluster.ENV_PARTITION}" in lines[0], out
    assert not calls.exists()


# ---- a real single-node Slurm -----------------------------------------------------------------


@pytest.fixture(scope="module")
def slurm():
    """A running single-node Slurm (scripts/slurm-local.sh up), taken down after the module."""
    if os.geteuid() != 0:
        pytest.skip("slurm: needs root (scripts/slurm-local.sh installs slurm-wlm and munge and "
                    "starts slurmctld and slurmd)")
    env = {**os.environ, cluster.ENV_PARTITION: PARTITION}
    res = subprocess.run(["bash", str(SCRIPT), "up"], env=env, capture_output=True, text=True,
                         timeout=900)
    if res.returncode in (2, 3, 4):  # not root, no packages, a Slurm of this machine's own
        pytest.skip((res.stderr.strip().splitlines() or ["slurm: unavailable"])[-1])
    assert res.returncode == 0, res.stdout + res.stderr
    try:
        yield
    finally:
        down = subprocess.run(["bash", str(SCRIPT), "down"], env=env, capture_output=True,
                              text=True, timeout=120)
        assert down.returncode == 0, down.stdout + down.stderr


@pytest.fixture(scope="module")
def slurm_run(slurm, tmp_path_factory):
    """The quick experiment through Slurm, in its own copy of the workflow."""
    work = copy_workflow(tmp_path_factory.mktemp("slurm"))
    t0 = time.monotonic()
    res = snakemake("--profile", "profiles/slurm", "--config", QUICK, cwd=work, env=slurm_env(),
                    timeout=1500)
    res.elapsed_s = time.monotonic() - t0
    out = res.stdout + res.stderr
    logs = "\n".join(f"--- {p}\n{p.read_text()[-2000:]}"
                     for p in sorted((work / ".snakemake" / "slurm_logs").rglob("*.log"))
                     if res.returncode != 0)
    assert res.returncode == 0, out[-8000:] + logs[-8000:]
    print(f"\nquick experiment through Slurm: {res.elapsed_s:.0f} s")
    return work, res


@pytest.mark.slurm
def test_slurm_tables_equal_local(slurm_run, request):
    slurm_work, slurm_res = slurm_run
    # the local run only once Slurm is there (a session fixture named here would run first)
    local_work, local_res = request.getfixturevalue("quick_run")
    # every table (Tables 1-2, 6, 7, 11, the comparisons, the dataset sizes, ...), timings aside
    # (MLflow's artifact copies sit under run ids, which differ between the runs)
    def csv_tables(work):
        return sorted(p.relative_to(work) for p in (work / "results").rglob("*.csv")
                      if not {"benchmarks", "mlruns"} & set(p.parts))
    tables = csv_tables(local_work)
    assert csv_tables(slurm_work) == tables
    assert {"table1.csv", "table2.csv", "table6.csv", "table7.csv", "table11.csv",
            "datasets.csv"} <= {p.name for p in tables}
    for name in tables:
        got, want = read_table(slurm_work / name), read_table(local_work / name)
        assert len(got) == len(want), name
        if not want:
            continue
        columns = [c for c in want[0] if not is_timing(c)]
        assert set(got[0]) == set(want[0]), name
        if name.name == "paper.csv":  # its rows quote Spearman's rho of the timed tables
            got, want = [without_timings(r) for r in got], [without_timings(r) for r in want]
        assert [{c: r[c] for c in columns} for r in got] == \
            [{c: r[c] for c in columns} for r in want], name
    # the feature table, every column (f_pc from the cage jobs included), bit for bit
    import pandas as pd

    feature_table = "results/features/features.parquet"
    pd.testing.assert_frame_equal(pd.read_parquet(slurm_work / feature_table),
                                  pd.read_parquet(local_work / feature_table), check_exact=True)
    # shown, not asserted: the overhead target is measured by benchmarks/slurm.py (median of
    # several pairs, alternating, on a quiet machine), never in a test. Here the Slurm run goes
    # first, so in a fresh clone it also pays numba's first compilations.
    print(f"\nquick experiment: local {local_res.elapsed_s:.0f} s, "
          f"through Slurm {slurm_res.elapsed_s:.0f} s")


@pytest.mark.slurm
def test_every_job_went_through_slurm(slurm_run):
    work, res = slurm_run
    out = res.stdout + res.stderr
    rules = jobs_by_rule(out)
    submitted = {m["job"]: (m["slurm"], Path(m["log"])) for m in SUBMITTED.finditer(out)}
    counts: dict[str, int] = {}
    for job in submitted:
        counts[rules[job]] = counts.get(rules[job], 0) + 1
    assert counts == REMOTE_JOBS, counts
    local = {rule for rule in rules.values() if rule not in REMOTE_JOBS}
    assert local == LOCAL_RULES | {"all"}, local
    assert re.search(r"^localrule tables:$", out, re.M)
    assert re.search(r"^localrule learn_tables:$", out, re.M)
    # the plugin's log of each job: written by the job-step executor inside the allocation
    slurm_ids = set()
    for job, (slurm_id, log) in submitted.items():
        assert log.is_file(), log
        assert f"rule_{rules[job]}" in log.parts and log.name == f"{slurm_id}.log", log
        text = log.read_text()
        assert "--executor slurm-jobstep" in text and f"rule {rules[job]}:" in text, log
        slurm_ids.add(slurm_id)
    assert len(slurm_ids) == len(submitted)
    # squeue (no accounting database) still knows them, under this run's job name
    run_name = re.search(r"SLURM run ID: (\S+)", out)[1]
    q = subprocess.run(["squeue", "-h", "--states=all", "--name", run_name, "-o", "%i|%T"],
                       capture_output=True, text=True, timeout=30)
    states = dict(line.split("|") for line in q.stdout.split())
    assert states == {i: "COMPLETED" for i in slurm_ids}, states
    # MLflow: every stage run nested under the parent; the Slurm ones tagged with their job id
    c = tracking.client(tracking.normalize_uri(f"sqlite:///{work / 'results' / 'mlflow.db'}"))
    exp = c.get_experiment_by_name("icrcage")
    runs = c.search_runs([exp.experiment_id], max_results=1000)
    parents = [r for r in runs if r.data.tags.get("icrcage.stage") == "pipeline"]
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    parent = parents[0].info.run_id
    assert tracking.TAG_SLURM_JOB not in parents[0].data.tags
    children = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == parent]
    # the learning jobs' fold runs sit one level lower, under their job's run
    ids = {r.info.run_id for r in children}
    folds = [r for r in runs if r.data.tags.get("mlflow.parentRunId") in ids]
    assert folds and all(r.data.tags["icrcage.stage"] == "learn.fold" for r in folds)
    assert len(runs) == 1 + len(children) + len(folds), "a stage run is not nested under the parent"
    tagged: dict[str, list[str]] = {}
    for r in children:
        assert r.info.status == "FINISHED", r.info.run_name
        stage = r.data.tags["icrcage.stage"]
        job = r.data.tags.get(tracking.TAG_SLURM_JOB)
        rule = stage
        if r.data.tags.get("icrcage.learn.step") == "tables":
            rule = "learn_tables"
        elif r.info.run_name == "physics correlations":
            rule = "physics_correlations"
        elif stage == "survey":
            rule = f"survey_{r.data.tags['icrcage.survey.step']}"
        if rule in LOCAL_RULES:
            assert job is None, (stage, job)
        else:
            assert job in slurm_ids, (stage, job)
            tagged.setdefault(stage, []).append(job)
    assert {k: len(v) for k, v in tagged.items()} == REMOTE_RUNS
    assert sorted(j for v in tagged.values() for j in v) == sorted(slurm_ids)


@pytest.mark.slurm
def test_slurm_unknown_partition_stops_in_one_line(slurm, tmp_path):
    work = copy_workflow(tmp_path)
    # a hang (e.g. a job pending forever on the missing partition) would fail as TimeoutExpired
    res = snakemake("--profile", "profiles/slurm", "--config", QUICK, cwd=work,
                    env=slurm_env(**{cluster.ENV_PARTITION: "nope"}), timeout=180)
    out = res.stdout + res.stderr
    assert res.returncode != 0, out
    lines = error_lines(out)
    assert len(lines) == 1 and lines[0].startswith("slurm: partition 'nope' does not exist "
                                                   f"(sinfo lists: {PARTITION}*)"), out
    assert "submitted with SLURM jobid" not in out
    run_name = re.search(r"SLURM run ID: (\S+)", out)[1]
    q = subprocess.run(["squeue", "-h", "--states=all", "--name", run_name], capture_output=True,
                       text=True, timeout=30)
    assert q.returncode == 0 and not q.stdout.strip()


def test_slurm_local_script_refuses_without_root():
    """Not root: one line, exit 2 (run as root, the script would start daemons: not done here)."""
    if os.geteuid() == 0:
        script = f"id() {{ echo 1000; }}; export -f id; exec bash {SCRIPT} up"
        res = subprocess.run(["bash", "-c", script], capture_output=True, text=True, timeout=30)
    else:
        res = subprocess.run(["bash", str(SCRIPT), "up"], capture_output=True, text=True,
                             timeout=30)
    assert res.returncode == 2, res.stdout + res.stderr
    assert res.stderr.strip().splitlines() == [
        "slurm-local: must run as root (it installs slurm-wlm/munge and starts slurmctld, "
        "slurmd, munged)"]
