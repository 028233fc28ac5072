# Config sweeps, the helpers of sweep.smk (docs/sweeps.md): plan the sweep (every point composed
# and checked before any job), load the workflow once per point as a Snakemake module, order the
# rules of points that share a stage folder, check that every rule writes inside them.

from icrcage import sweep as sweeps
from icrcage import sweep_tracking

SWEEP = (
    checked(sweeps.plan, OVERRIDES, config["sweep"], config.get("sweep_name"), config_dir=CONFIG_DIR)
    if config.get("sweep")
    else None
)


def sweep_profile_resources(plan):
    """The profile's per-rule threads and resources (set-threads, set-resources in
    profiles/slurm) for the points' copies as well. Snakemake looks them up by the full name
    (`<module>_<rule>`), so without this the points' jobs got the default resources only."""
    settings = workflow.resource_settings
    for table in (settings._parsed_overwrite_resources, settings._parsed_overwrite_threads):
        for name, value in list(table.items()):
            for point in plan.points:
                table.setdefault(f"{point.module}_{name}", value)


def sweep_load_points(plan):
    """One module per point, its rules `<module>_<rule>`; an error of a point's config that only
    the workflow checks (an object that does not exist) names the point."""
    for point in plan.points:
        workflow.module(
            point.module,
            snakefile=workflow.main_snakefile,
            config=sweeps.module_config(point),
            replace_prefix=point.replace_prefix(),
        )
        try:
            workflow.userule(rules=["*"], from_module=point.module, name_modifier=f"{point.module}_*")(
                lambda: None
            )
        except SystemExit as exc:
            stop(f"sweep point {point.name}: {str(exc.code).removeprefix('error: ')}")


def sweep_rule_names(point):
    return [r.name for r in workflow.rules if r.name.startswith(f"{point.module}_")]


def sweep_order_rules(plan):
    """Points that share a stage folder have rules making the same files: the first point's
    rule makes them (its config agrees with the others' on everything the stage reads)."""
    first = plan.points[0].module
    for name in sweep_rule_names(plan.points[0]):
        base = name.removeprefix(f"{first}_")
        workflow.ruleorder(*(f"{p.module}_{base}" for p in plan.points))
        if base in workflow._localrules:
            workflow.localrules(*(f"{p.module}_{base}" for p in plan.points))


def sweep_check_paths(plan):
    """Every file of a point's rules lies in its stage folders: a rule writing elsewhere (a new
    stage missing from icrcage.sweep.STAGES) would let one point's files stand for another's."""
    for point in plan.points:
        for name in sweep_rule_names(point):
            job_rule = workflow.get_rule(name)
            for f in [*job_rule.output, *job_rule.log]:
                if not str(f).startswith(f"{sweeps.STAGES_DIR}/"):
                    stop(
                        f"sweep: rule {name.removeprefix(point.module + '_')} writes {f}, outside the "
                        f"stage folders; add its stage to icrcage.sweep.STAGES"
                    )


def sweep_point_runs(parent_id):
    """At the start (main process, the invocation's run open): one MLflow run per point under
    it; the jobs find their point's run through the runs file (icrcage.sweep_tracking)."""
    path = sweep_tracking.start_point_runs(SWEEP, parent_id, TRACKING)
    PARENT_RUN["children"].extend(sweep_tracking.read_runs(path)["points"].values())
    return {tracking.ENV_SWEEP_RUNS: str(path)}


def sweep_targets():
    """What every point's `rule all` asks for."""
    return [f for p in SWEEP.points for f in getattr(rules, f"{p.module}_all").input]


if SWEEP is not None:
    sweep_profile_resources(SWEEP)
    sweep_load_points(SWEEP)
    sweep_order_rules(SWEEP)
    sweep_check_paths(SWEEP)
    PARENT_RUN["name"] = f"sweep-{SWEEP.name}"
    PARENT_RUN["tags"] = {
        "icrcage.sweep": SWEEP.name,
        "icrcage.sweep.keys": " ".join(a.key for a in SWEEP.axes),
        "icrcage.sweep.points": len(SWEEP.points),
    }
    PARENT_RUN["on_start"].append(sweep_point_runs)
    # a Slurm job gets the runs file's name as it gets the parent run's id (common.smk)
    if workflow.is_main_process:
        os.environ.setdefault(tracking.ENV_SWEEP_RUNS, "")
    workflow.register_envvars(tracking.ENV_SWEEP_RUNS)
