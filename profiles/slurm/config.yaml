# Snakemake 9 profile for a Slurm cluster (snakemake-executor-plugin-slurm 2.8, in environment.lock):
#
#   export ICRCAGE_SLURM_PARTITION=<partition>           # see `sinfo -s`
#   .venv/bin/snakemake --profile profiles/slurm --config overrides="experiment=quick"
#
# Every job with a shell command becomes one Slurm job (sbatch; the tables and learn_tables run on the submit
# host, see `localrules` in workflow/rules/report.smk and learn.smk); the workflow profile profiles/default/ still
# applies underneath (rerun triggers, printed shell commands). Per-rule resources that follow from
# the config are set in the rules themselves: icr's threads (= cpus-per-task) from the variant
# (cpu-t2: 2), its mem_mb from the mesh's triangle count, one GPU for a cuda-* variant (and for
# icr.backend=auto's variant when ICRCAGE_GPU_PARTITION is set)
# (workflow/rules/common.smk). Before the first job, the workflow checks that the Slurm commands
# are on PATH and that the partition exists, and stops with one line if not.
#
# For a real site, set below (or on the command line, e.g. --default-resources slurm_account=abc):
#   slurm_partition   the partition (here from $ICRCAGE_SLURM_PARTITION)
#   slurm_account     the account to charge, if the site wants one: add  slurm_account: "'<acct>'"
#   runtime / mem_mb  limits (minutes / MB) that fit the site's queues
#   GPU partition     export ICRCAGE_GPU_PARTITION=gpu (every icr job goes there; cuda-* and auto-*
#                     variants ask for one GPU)
#   GPU model         export ICRCAGE_GPU_MODEL=a100 (the icr jobs that ask for a GPU ask --gpus=a100:1)
executor: slurm
jobs: 100                      # Slurm jobs queued or running at once
latency-wait: 60               # a shared filesystem may show a job's outputs late
max-status-checks-per-second: 1

default-resources:
  # '$VAR' is expanded when a job's resources are evaluated; unset, the check at start says so
  slurm_partition: "'$ICRCAGE_SLURM_PARTITION'"
  runtime: 60                  # minutes
  mem_mb: 2000
  # slurm_account: "'<account>'"

set-resources:
  mesh:                        # clean + remesh one object: seconds to a few minutes
    runtime: 20
    mem_mb: 4000
  icr:                         # mem_mb comes from the mesh size (icr_mem_mb); the paper's largest
    runtime: 120               #   objects take minutes per variant on one core
  figures:                     # one object's two PNGs
    runtime: 10
  features:                    # the 2D feature stage, one job
    runtime: 30
  cage:                        # one object's 4,950 grasps: minutes on one core (the ring ~4)
    runtime: 30
  physics:                     # one object's 4,950 grasps x 16 trials: about a minute on one core
    runtime: 30
  learn_cv:                    # one structure x 10 folds on D_S: minutes on one core
    runtime: 60
  learn_ablation:              # the best structure without one feature, 10 folds
    runtime: 60
  learn_predict:               # the best structure on all of a dataset's rows
    runtime: 30
  learn_figures:               # the best grasps of every object
    runtime: 15

# Executor plugin settings (snakemake --help, "slurm" section)
slurm-status-command: squeue   # no accounting database needed (sacct needs slurmdbd)
slurm-init-seconds-before-status-checks: 5   # then polled at most once a second (above)
slurm-jobname-prefix: icrcage
slurm-keep-successful-logs: true   # .snakemake/slurm_logs/rule_<rule>/<wildcards>/<jobid>.log
slurm-delete-logfiles-older-than: 14
