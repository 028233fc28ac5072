# icrcage: regenerate the tables and figures of the ICR thesis.
#
#   snakemake --cores 2                                        # the paper (experiment=paper)
#   snakemake --cores 2 --config overrides="experiment=quick"  # the same DAG on small inputs
#   snakemake --cores 2 --config overrides="experiment=quick icr.thetas=[10,20]"
#   snakemake --report results/report.html                     # browsable report of the outputs
#
# The Hydra tree in config/ is composed once (workflow/rules/common.smk); each rule gets its own
# section through params and calls the stage CLI `icrcage <stage> ...`. Defaults for the command
# line are in profiles/default/config.yaml.


include: "workflow/rules/common.smk"
# Config sweeps (`--config sweep="key=a,b ..."`, docs/sweeps.md): SWEEP_TARGETS, the sweep's
# summary, stands for `rule all`'s files (it asks for every point's); empty without a sweep.
include: "workflow/rules/sweep.smk"


report: "workflow/report/workflow.rst"


rule all:
    input:
        SWEEP_TARGETS or final_outputs(),
    default_target: True


include: "workflow/rules/mesh.smk"
include: "workflow/rules/icr.smk"
include: "workflow/rules/report.smk"
include: "workflow/rules/cage.smk"
include: "workflow/rules/physics.smk"
include: "workflow/rules/features.smk"
include: "workflow/rules/learn.smk"
include: "workflow/rules/survey.smk"
