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


report: "workflow/report/workflow.rst"


rule all:
    input:
        final_outputs(),
    default_target: True


include: "workflow/rules/mesh.smk"
include: "workflow/rules/icr.smk"
include: "workflow/rules/report.smk"
include: "workflow/rules/cage.smk"
include: "workflow/rules/features.smk"
include: "workflow/rules/learn.smk"
include: "workflow/rules/survey.smk"
