# Config sweeps (docs/sweeps.md): `--config overrides="..." sweep="key=a,b key2=range(3)"
# [sweep_name=NAME]`. Every point of the grid is this workflow again, loaded as a Snakemake module
# with the point's config and its paths moved into stage folders named by a hash of what each
# stage reads (icrcage.sweep.STAGES); points that agree on a stage share its folder, so Snakemake
# runs the stage once (sweep_common.smk). `sweep_summary` lines the points up; `rule all` asks for
# it (SWEEP_TARGETS). Without `sweep=` nothing here is defined and a plain run keeps its paths.


include: "sweep_common.smk"


if SWEEP is not None:

    # small tables in, small tables out: on a cluster it runs on the submit host
    localrules:
        sweep_summary,

    rule sweep_summary:
        input:
            sweep_targets(),
        output:
            csv=report(
                f"{SWEEP.dir}/summary.csv", caption="../report/sweep.rst", category="Sweep"
            ),
            md=f"{SWEEP.dir}/summary.md",
            figures=report(
                directory(f"{SWEEP.dir}/figures"),
                patterns=["{headline}.png"],
                caption="../report/sweep_figures.rst",
                category="Sweep",
            ),
        log:
            f"{SWEEP.dir}/logs/summary.log",
        params:
            overrides=" ".join(OVERRIDES),
            sweep=config["sweep"],
            name=SWEEP.name,
        conda:
            "../envs/icrcage.yaml"
        shell:
            "icrcage sweep summary --overrides {params.overrides:q} --sweep {params.sweep:q}"
            " --name {params.name:q} > {log:q} 2>&1"


SWEEP_TARGETS = [*rules.sweep_summary.output] if SWEEP is not None else []
