# icrcage: one Hydra config tree for the whole pipeline.
#
# Compose it with `icrcage.config.compose(overrides)`; the Snakefile does so once, every stage CLI
# does so on its own (`icrcage <stage> key=value ...`). Pick a preset with `experiment=paper|quick`
# and change any key with `section.key=value`, e.g. `icr.thetas=[10,20]`.
defaults:
  - mesh: default
  - icr: default
  - report: default
  - cage: default
  - physics: default
  - features: default
  - learn: default
  - survey: default
  - tracking: default
  - experiment: paper
  - _self_

# The preset's name (set by config/experiment/<name>.yaml); tags the MLflow parent run.
name: ???
