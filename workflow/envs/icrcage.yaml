# Software of every rule: the icrcage package with its pinned dependencies (environment.lock).
# Used only with `snakemake --software-deployment-method conda`; by default the rules run the
# `icrcage` of the current environment (make venv: .venv/ from the same lock file).
# pip runs in this file's folder, so the paths are relative to workflow/envs/.
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python=3.11
  - pip
  - pip:
      - -r ../../environment.lock
      - -e ../..
