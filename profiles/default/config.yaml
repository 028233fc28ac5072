# Workflow-specific default profile: Snakemake reads profiles/default/ next to the Snakefile
# (or in the working directory) unless told `--workflow-profile none`. Command-line flags win.
cores: 2
rerun-triggers: [mtime, params, input, software-env, code]
printshellcmds: true
keep-going: false
show-failed-logs: true
