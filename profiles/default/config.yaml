# Workflow-specific default profile: Snakemake reads profiles/default/ next to the Snakefile
# (or in the working directory) unless told `--workflow-profile none`. Command-line flags win.
cores: 2
rerun-triggers: [mtime, params, input, software-env, code]
printshellcmds: true
keep-going: false
# after a crash or kill -9, a plain rerun redoes the jobs that were cut off (no --rerun-incomplete)
rerun-incomplete: true
show-failed-logs: true
