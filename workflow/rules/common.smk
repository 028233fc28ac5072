# Shared helpers: compose the Hydra tree once, choose files, narrow each rule's config section,
# and the MLflow parent run of this invocation.

import os
import sys
from pathlib import Path

from snakemake.utils import min_version

from icrcage import cluster
from icrcage import config as icfg
from icrcage import schemas
from icrcage import run_records
from icrcage import tracking
from icrcage.errors import UserError
from icrcage.grasp2d.stage import input_files as feature_inputs
from icrcage.grasp2d.stage import output_files as feature_outputs
from icrcage.mesh.sources import object_names
from icrcage.mesh.sources import source_files as mesh_source_files
from icrcage.names import OBJECT_NAME

min_version("9.0")

# Jobs call the stage CLI `icrcage`: find it beside the Python that runs this workflow, so that
# `.venv/bin/snakemake` works without an activated environment.
os.environ.update(
    PATH=os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")])
)

# ---- configuration: composed once, from `--config overrides="key=value ..."` ----------------


def stop(message):
    """End the run with one line naming the bad value (a config or input error), no traceback."""
    sys.exit(f"error: {message}")


def checked(function, *args, **kwargs):
    """``function(*args, **kwargs)``; a UserError (impossible config value, missing input) stops
    the run with its one line instead of Snakemake's traceback."""
    try:
        return function(*args, **kwargs)
    except UserError as exc:
        stop(exc)


CONFIG_DIR = Path(workflow.basedir) / "config"
OVERRIDES = checked(icfg.split_overrides, config.get("overrides", ""))
CFG = checked(schemas.compose, OVERRIDES, config_dir=CONFIG_DIR)
checked(icfg.validate_dag, CFG)
MESH = icfg.section(CFG, "mesh")
ICR = icfg.section(CFG, "icr")
REPORT = icfg.section(CFG, "report")
TRACKING = icfg.section(CFG, "tracking")
FEATURES = icfg.section(CFG, "features")
CAGE = icfg.section(CFG, "cage")
LEARN = icfg.section(CFG, "learn")

# Stage CLIs that compose the tree themselves read this same folder.
os.environ.update({icfg.ENV_CONFIG_DIR: str(CONFIG_DIR)})

# Jobs that run elsewhere (a Slurm job, a cloud executor) get the tracking URI and the parent run
# id of this invocation through `envvars`. Declared variables must exist when the Snakefile is
# read, so the main process sets them now; onstart fills in the parent run id.
if workflow.is_main_process:
    os.environ.setdefault(tracking.ENV_URI, tracking.tracking_uri(TRACKING))
    os.environ.setdefault(tracking.ENV_PARENT, "")
    os.environ.setdefault(tracking.ENV_RECORDS, "")


envvars:
    tracking.ENV_URI,
    tracking.ENV_PARENT,
    tracking.ENV_RECORDS,


MESH_OBJECTS = checked(object_names, MESH)
MESH_SOURCES = checked(mesh_source_files, MESH)  # object -> its user file (none: config only)
ICR_OBJECTS = list(ICR["objects"] or MESH_OBJECTS)
_unknown = sorted(set(ICR_OBJECTS) - set(MESH_OBJECTS))
if _unknown:
    stop(
        f"icr.objects: {', '.join(_unknown)} not among the mesh objects ({', '.join(MESH_OBJECTS)})"
    )
THETAS = [icfg.theta_label(t) for t in ICR["thetas"]]
VARIANTS = icfg.icr_variants(ICR)
MAIN_VARIANT = icfg.main_variant(ICR)
FIGURE_THETA = icfg.theta_label(ICR["figure_theta"])
FIGURE_OBJECTS = list(REPORT["figures"]["objects"] or ICR_OBJECTS)
_unknown = sorted(set(FIGURE_OBJECTS) - set(ICR_OBJECTS))
if _unknown:
    stop(
        f"report.figures.objects: {', '.join(_unknown)} not among the ICR objects ({', '.join(ICR_OBJECTS)})"
    )
FEATURE_FILES = checked(feature_outputs, FEATURES)  # role -> files of the 2D feature stage (chapter 4)
FEATURE_INPUTS = checked(feature_inputs, FEATURES)  # its polygon files, silhouette images, label files


wildcard_constraints:
    object=OBJECT_NAME,  # icrcage.names: the rule the stages check every name against
    theta=r"[0-9]+(\.[0-9]+)?",
    variant=r"[A-Za-z0-9_]+-t[0-9]+",


# ---- files -----------------------------------------------------------------------------------


def icr_summaries():
    """Every summary.json the tables read: objects x thetas x variants."""
    return expand(
        "results/icr/{object}/theta{theta}/{variant}/summary.json",
        object=ICR_OBJECTS,
        theta=THETAS,
        variant=VARIANTS,
    )


def stage_outputs():
    """The regenerated tables and figures of every stage (chapters 3 and 4)."""
    return [
        *expand("results/tables/table{n}.{ext}", n=[1, 2], ext=["csv", "md"]),
        *expand("results/figures/fig{n}_{object}.png", n=[8, 9], object=FIGURE_OBJECTS),
        *FEATURE_FILES["table"],
        *FEATURE_FILES["datasets"],
        *FEATURE_FILES["figures"],
        *cage_targets(),
        *physics_targets(),
        *learn_targets(),
        *survey_targets(),
    ]


# the paper's index (icrcage report), which reads them all
PAPER_FILES = [f"{REPORT['paper_dir']}/paper.{ext}" for ext in ("csv", "md")]
# the ICR jobs' MLflow runs: each job's record, logged at once by rule icr_mlflow into its index
ICR_RECORD = "results/icr/{object}/theta{theta}/{variant}/mlflow_run.json"
ICR_MLFLOW_INDEX = "results/logs/report/icr_mlflow.json"
# every other job's MLflow run: a record written here ($ICRCAGE_RUN_RECORDS), logged when the
# invocation ends (onsuccess, onerror), so that no job imports MLflow
STAGE_RECORDS = "results/logs/mlflow_records"


def final_outputs():
    """The targets of the default rule: every stage's tables and figures, the paper's index and
    the ICR jobs' MLflow runs."""
    return [*stage_outputs(), *PAPER_FILES, ICR_MLFLOW_INDEX]


def icr_root(input):
    """results/icr, the folder above <object>/theta<theta>/<variant>/summary.json."""
    return str(Path(input.summaries[0]).parents[3])


def folder_of(path):
    return str(Path(path).parent)


# ---- config of each job: only what it depends on, as Hydra overrides for the stage CLI ----


def mesh_overrides(name):
    """The mesh section narrowed to one object: the global settings and objects.<name>, or the
    folders/clouds when the object is a file found there (out_dir: the rule passes out=)."""
    section = {k: v for k, v in MESH.items() if k not in ("objects", "folders", "clouds", "out_dir")}
    # a null reconstruction option is the YAML's own value: left out, the job's params stay those
    # of runs made before the key was written down (mesh.cloud.radii)
    section["cloud"] = {k: v for k, v in MESH["cloud"].items() if v is not None}
    if MESH["objects"].get(name) is not None:
        section["objects"] = {name: MESH["objects"][name]}
    else:
        section.update(folders=MESH["folders"], clouds=MESH["clouds"])
    return icfg.to_overrides("mesh", section)


def mesh_inputs(wildcards):
    """The file a mesh job reads: the user's mesh or point cloud (an edit reruns the job); a
    generated or YCB object has none, its config section (params) is what it depends on."""
    return MESH_SOURCES.get(wildcards.object, [])


def icr_backend(variant):
    return icfg.parse_variant(variant)[0]


def icr_threads(variant):
    return icfg.parse_variant(variant)[1]


def icr_job_threads(variant):
    """Cores a job reserves: a timed variant, run locally, takes them all (icr.timing.exclusive),
    so that no other job shares the machine while it is timed; on a cluster it asks for its own
    threads only."""
    exclusive = ICR["timing"].get("exclusive", True)
    if exclusive and variant in ICR["timing"]["backends"] and workflow.local_exec:
        return max(icr_threads(variant), workflow.cores)
    return icr_threads(variant)


def icr_mem_mb(wildcards, input):
    """Memory (MB) of an ICR job, from its mesh's triangle count (deferred until the mesh exists)."""
    return cluster.icr_mem_mb(cluster.ply_faces(input.mesh))


def icr_gpu(wildcards):
    """GPUs of an ICR job (the plugin's `gpu` resource): one for a cuda-* variant, and for an
    auto-* one when $ICRCAGE_GPU_PARTITION names a GPU partition; else none."""
    return cluster.icr_gpus(wildcards.variant, cluster.gpu_partition())


def icr_gpu_model(wildcards):
    """The GPU model a job that asks for a GPU names ($ICRCAGE_GPU_MODEL; empty: any GPU)."""
    return cluster.gpu_model() if icr_gpu(wildcards) else ""


def icr_partition():
    """The ICR jobs' partition when $ICRCAGE_GPU_PARTITION is set (every variant, so that the
    timed ones of Table 1 run on the same kind of node); else nothing: the profile's."""
    partition = cluster.gpu_partition()
    return {"slurm_partition": partition} if partition else {}


def icr_repeats(variant):
    """Runs of an ICR job (median kept): icr.timing.repeats(_by_variant) for timed variants."""
    return icfg.timing_repeats(ICR, variant)


def icr_opening_option():
    """`--max-opening D` when icr.max_opening is set (the hand's opening, mesh units), else ''."""
    d = ICR.get("max_opening")
    return "" if d is None else f"--max-opening {float(d)!r}"


def tables_overrides():
    """What the tables read: report.* but figures (analogues of the ICR objects only), and the
    ICR selection (objects resolved, thetas); not the folders (the rule names its own paths)."""
    skip = ("figures", "analogues", "tables_dir", "figures_dir", "paper_dir")
    tables = {k: v for k, v in REPORT.items() if k not in skip}
    analogues = {o: REPORT["analogues"][o] for o in ICR_OBJECTS if o in REPORT.get("analogues", {})}
    icr = {"objects": ICR_OBJECTS, "thetas": ICR["thetas"]}
    return (
        icfg.to_overrides("report", {**tables, "analogues": analogues})
        + icfg.to_overrides("icr", icr)
    )


def figures_overrides():
    """The drawing settings of report.figures (not its object list) and the figures' theta."""
    figures = {k: v for k, v in REPORT["figures"].items() if k != "objects"}
    return icfg.to_overrides("report.figures", figures) + [
        f"++icr.figure_theta={ICR['figure_theta']}"
    ]


def paper_overrides(wildcards, input):
    """What the paper's index reads: the folder of every stage's files (Tables 1-2 and Figures
    8-9 where the rule's inputs are, the rest as the config names them) and which stages run."""
    from icrcage.report.paper import PAPER, config_value

    tree = {**CFG, "features": FEATURES, "survey": SURVEY}
    values = {item.folder: config_value(tree, item.folder) for item in PAPER}
    values["report.tables_dir"] = folder_of(input.tables[0])
    if input.figures:
        values["report.figures_dir"] = folder_of(input.figures[0])
    values.update({k: config_value(tree, k) for item in PAPER for k in item.requires})
    values["survey.raters"] = SURVEY["raters"]
    out = []
    for key, value in values.items():
        prefix, name = key.rsplit(".", 1)
        out += icfg.to_overrides(prefix, {name: value})
    return out


def features_overrides():
    """The whole features section (the stage is one job) but cage_dir, which
    features_cage_overrides sets."""
    return icfg.to_overrides("features", {k: v for k, v in FEATURES.items() if k != "cage_dir"})


# ---- partial cages (thesis 3.1): icrcage.cage, rules in cage.smk -----------------------------


from icrcage.cage import sources as cage_sources  # noqa: E402
from icrcage.cage.settings import output_files as cage_outputs  # noqa: E402

# role -> files: tables (one per object of the feature table, or of cage.objects), figures
CAGE_FILES = checked(cage_outputs, CAGE, FEATURES)
CAGE_FIGURES = (
    [f"{CAGE['figures_dir']}/fig{n}_cage_{{object}}.png" for n in (2, 3)]
    if CAGE["enabled"] and CAGE["figures"]["enabled"]
    else []
)


def cage_targets():
    """Files of the partial-cage stage that `rule all` asks for."""
    return [*CAGE_FILES["tables"], *CAGE_FILES["figures"]]


def cage_polygon(wildcards):
    """The file a cage job reads: config/objects2d/<object>.yaml, or the silhouette's image."""
    return cage_sources.input_files(wildcards.object, FEATURES)


def cage_overrides(wildcards):
    """The cage section but its object list (a job is one object), the contacts it shares with
    the feature table, and where the object's polygon comes from (icrcage.cage.sources)."""
    return cage_sources.job_overrides(CAGE, FEATURES, wildcards.object)


def features_cage_overrides():
    """Where the feature table reads f_pc: the cage tables' folder, or nowhere (f_pc NaN)."""
    folder = CAGE["out_dir"] if CAGE["enabled"] else None
    return icfg.to_overrides("features", {"cage_dir": folder})


# ---- physics labels D_P (issue 13): icrcage.physics, rules in physics.smk --------------------


from icrcage.physics import settings as physics_settings  # noqa: E402

PHYSICS = icfg.section(CFG, "physics")
PHYSICS_ON = bool(PHYSICS["enabled"])
# role -> files: tables (one per object of the feature table, or of physics.objects), figures
PHYSICS_FILES = checked(physics_settings.output_files, PHYSICS, FEATURES)
checked(physics_settings.check_objects, PHYSICS, FEATURES)
# The feature table reads the labels (label_D_P) and the learning stage trains on D_P only when
# the stage runs: features.labels.physics names the tables' folder (null: no D_P).
FEATURES.setdefault("labels", {})["physics"] = PHYSICS["out_dir"] if PHYSICS_ON else None
PHYSICS_CORRELATIONS = checked(physics_settings.correlation_files, PHYSICS) if PHYSICS_ON else []


def physics_targets():
    """Files of the physics stage that `rule all` asks for (tables, figures, correlations)."""
    return [*PHYSICS_FILES["tables"], *PHYSICS_FILES["figures"], *PHYSICS_CORRELATIONS]


def physics_overrides(wildcards):
    """The physics section but its object list, and what the job needs of the features section."""
    return physics_settings.job_overrides(PHYSICS, FEATURES, wildcards.object)


def physics_correlations_overrides(wildcards):
    """The physics section but its folders, and where the feature table is (Snakemake's params
    trigger tracks these; it leaves out params derived from output paths)."""
    section = {k: v for k, v in PHYSICS.items() if k not in ("tables_dir", "figures_dir")}
    return icfg.to_overrides("physics", section) + icfg.to_overrides(
        "features", {"out_dir": FEATURES["out_dir"]}
    )


def physics_correlations_folders(wildcards, output):
    """The tables and figures folders, those of the rule's outputs (a sweep moves the
    correlations' files apart from the simulations', icrcage.sweep.STAGES)."""
    folders = {"tables_dir": str(Path(output[0]).parent)}
    if len(output) > 2:  # the figures
        folders["figures_dir"] = str(Path(output[2]).parent)
    return icfg.to_overrides("physics", folders)


# ---- learning grasp quality (thesis 4.5): icrcage.learn, rules in learn.smk -----------------


from icrcage.learn import datasets as learn_datasets  # noqa: E402
from icrcage.learn import settings as learn_settings  # noqa: E402
from icrcage.learn.datasets import SYNTHETIC as LEARN_SYNTHETIC  # noqa: E402

LEARN_ON = bool(LEARN.get("enabled", False))
LEARN_SECTION = learn_settings.merged(LEARN)
LEARN_DATASETS = (
    [d.name for d in checked(learn_datasets.dataset_list, FEATURES, LEARN_SECTION)]
    if LEARN_ON
    else []
)
LEARN_ABLATION = checked(
    learn_settings.ablation_features, LEARN_SECTION, bool(CAGE.get("enabled", False))
)
LEARN_OBJECTS = [Path(f).stem for f in FEATURE_FILES["objects"]]
LEARN_FIGURES = checked(learn_settings.figure_files, LEARN_SECTION, LEARN_OBJECTS)
if LEARN_ON and LEARN_SYNTHETIC not in LEARN_DATASETS:
    stop("learn: Table 6 needs D_S (features.labels.synthetic=true, D_S in learn.datasets)")


def learn_cv_files(dataset, structure, drop=None):
    """cv.json, oof.parquet, models.pt of one CV job."""
    folder = learn_settings.cv_dir(LEARN_SECTION, dataset, structure, drop)
    return [str(folder / f) for f in learn_settings.CV_FILES]


def learn_prediction_files(dataset):
    out = Path(LEARN_SECTION["out_dir"])
    return [str(out / "predictions" / f"{dataset}.parquet"), str(out / "models" / f"{dataset}.pt")]


def learn_tables_inputs():
    """Every CV result the tables merge: the structures on D_S, the best one on each dataset and
    its ablations."""
    s, best = LEARN_SECTION, LEARN_SECTION["best"]
    out = [f for st in s["structures"] for f in learn_cv_files(LEARN_SYNTHETIC, st)]
    for d in LEARN_DATASETS:
        out += learn_cv_files(d, best) if d != LEARN_SYNTHETIC else []
        out += [f for feat in LEARN_ABLATION for f in learn_cv_files(d, best, feat)]
    return out


def learn_table_files():
    return learn_settings.table_files(LEARN_SECTION, FEATURES) if LEARN_ON else []


def learn_targets():
    """Files of the learning stage that `rule all` asks for."""
    if not LEARN_ON:
        return []
    return [*learn_table_files(), *LEARN_FIGURES["summary"], *LEARN_FIGURES["best"]]


def learn_tables_overrides():
    """The tables read every learn key but the figures' settings."""
    figure_keys = ("best_grasps", "figures", "figures_dir")
    return learn_overrides(*[k for k in LEARN_SECTION if k not in figure_keys])


def learn_overrides(*keys):
    """The learn keys a job depends on (all when none are named), and the label files (which
    datasets exist), as Hydra overrides."""
    section = {k: v for k, v in LEARN_SECTION.items() if not keys or k in keys}
    return icfg.to_overrides("learn", section) + icfg.to_overrides(
        "features.labels", FEATURES.get("labels") or {}
    )


# ---- the grasp survey (thesis 4.3): icrcage.survey, rules in survey.smk -----------------------


from icrcage.survey import settings as survey_settings  # noqa: E402
from icrcage.survey import tables as survey_tables  # noqa: E402

SURVEY = checked(survey_settings.check_section, CFG.get("survey") or {"enabled": False})
# the expert plan and the rater tables need the network of survey.predictions (learn predict)
SURVEY_ON = bool(SURVEY["enabled"]) and LEARN_ON
SURVEY_PLAN = str(survey_settings.plan_path(SURVEY))
SURVEY_RATERS = [str(p) for p in checked(survey_settings.rater_files, SURVEY["raters"])]
SURVEY_TABLES = checked(survey_tables.output_files, SURVEY) if SURVEY_ON else []


def survey_targets():
    """The survey's plan and its rater tables, which `rule all` asks for."""
    return [SURVEY_PLAN, *SURVEY_TABLES] if SURVEY_ON else []


def survey_predictions():
    """The predictions parquet of the survey.predictions network (the expert plan's groups)."""
    return learn_prediction_files(SURVEY["predictions"])[0]


def survey_duplicates():
    """The duplicates files beside the rater files (consistency), those that exist."""
    files = [survey_settings.duplicates_file(Path(p)) for p in SURVEY_RATERS]
    return [str(p) for p in files if p.is_file()]


def survey_overrides():
    """The survey section, and the friction angle of the volunteer plan's force closure."""
    return icfg.to_overrides("survey", SURVEY) + icfg.to_overrides(
        "features", {"theta_deg": FEATURES["theta_deg"]}
    )


# ---- MLflow: one parent run per invocation, stage runs nested under it ----------------------

# A sweep (sweep_common.smk) names and tags it and opens its points' runs beneath it: each of
# on_start takes the run id and returns variables for the jobs; children end FAILED on an error.
PARENT_RUN = {"id": None, "name": None, "tags": {}, "on_start": [], "children": []}


onstart:
    # Main process only, before any job: creates the database and the experiment once, so
    # concurrent jobs never race on schema creation; jobs inherit the exported variables.
    if workflow.is_main_process:
        if workflow.executor_plugin is not None and workflow.executor_plugin.name == "slurm":
            # one clear line for a Slurm that is missing or a partition that does not exist
            cluster.slurm_preflight(cluster.job_partitions(workflow.dag.needrun_jobs()))
        uri = tracking.tracking_uri(TRACKING)
        run_id = tracking.start_parent_run(
            TRACKING,
            run_name=PARENT_RUN["name"] or f"pipeline-{CFG['name']}",
            params=CFG,
            tags={"icrcage.experiment": CFG["name"], "icrcage.overrides": " ".join(OVERRIDES),
                  **PARENT_RUN["tags"]},
        )
        PARENT_RUN["id"] = run_id
        env = {tracking.ENV_URI: uri}
        if run_id:
            env[tracking.ENV_PARENT] = run_id
            env[tracking.ENV_RECORDS] = str(Path(STAGE_RECORDS).resolve())
            print(f"MLflow parent run {run_id} ({uri.split('?')[0]})")
            for hook in PARENT_RUN["on_start"]:
                env.update(hook(run_id))
        else:
            env[tracking.ENV_ENABLED] = "0"
        os.environ.update(env)


def log_stage_records():
    """Log the jobs' run records (STAGE_RECORDS) into the store, one line saying how many."""
    if PARENT_RUN["id"]:
        done = run_records.log_folder(STAGE_RECORDS, TRACKING)
        print(f"MLflow: {done['new']} stage run(s) logged from {STAGE_RECORDS}"
              + (f", {done['left']} record(s) left there (see the warnings)" if done["left"]
                 else ""))


onsuccess:
    log_stage_records()
    tracking.end_parent_run(PARENT_RUN["id"], "FINISHED", TRACKING, log_file=log)


onerror:
    log_stage_records()
    for child in PARENT_RUN["children"]:
        tracking.end_parent_run(child, "FAILED", TRACKING)
    tracking.end_parent_run(PARENT_RUN["id"], "FAILED", TRACKING, log_file=log)
