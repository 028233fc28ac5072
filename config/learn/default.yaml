# Learning grasp quality (thesis 4.5): icrcage.learn, `icrcage learn <step> [--args] key=value ...`.
# Reads features.out_dir/features.parquet and features.objects_dir/<object>.json; writes under
# out_dir (CV results, models, predictions), tables_dir (Tables 6, 7, 11, comparisons) and
# figures_dir (Figures 17, 18, best grasps). The one source of the section's defaults: the Python API
# (icrcage.learn.settings.merged, TrainSettings, GraspQualityRegressor) reads what a caller leaves out
# from here (icrcage.config.section_defaults); icrcage.learn.settings.LearnSettings is its schema;
# see docs/learn.md.
enabled: true
structures: [N_t1, N_t3, N_t5, N_t11, N_t5d, N_t10d, N_t20d,    # Table 6, on D_S
             N_m1, N_m3, N_m5, N_m11, N_m5d, N_m10d, N_m20d]
best: N_t20d                # the structure of Table 7, Table 11 and the best-grasp figures
datasets: null              # null: D_S, every user label file, their combinations; or a list of names
combinations: true          # D_ab ... D_abc: every combination of two or more user label files
folds: 10                   # k of the k-fold cross-validation (sklearn KFold, shuffled)
seed: 0                     # folds; fold k's network gets seed + k, the final network seed
threads: 1                  # torch threads per job (Snakemake spreads the jobs over the cores)
train:
  generations: 50           # evolutionary initialisation (thesis: 50)
  population: 32
  elite: 2                  # best networks kept unchanged each generation
  tournament: 3             # networks per tournament when choosing a parent
  mutation_rate: null       # probability of mutating a weight; null: 1 / number of weights
  mutation_std: 0.1
  fitness_rows: 2048        # training rows drawn once per fit to rank the population
  iterations: 250           # L-BFGS iterations, full batch (thesis: 250 quasi-Newton iterations)
  history_size: 50          # L-BFGS memory
  dtype: float32            # float32 | float64 of weights and inputs; L-BFGS stops early only on an exact stall
ablation:
  enabled: true             # Table 11: the best structure with one feature removed at a time
  features: null            # null: the eight thesis features, and f_pc when the cage stage runs
predict:
  fallback: true            # grasps lacking a feature of the network (f_pc of a silhouette): the
                            # same structure trained on the same rows without it rates them
best_grasps:
  k: 20                     # grasps drawn per panel (thesis: the best 20)
compare:
  datasets: null            # predicted-vs-labelled comparisons for these datasets; null: all
out_dir: results/learn
tables_dir: results/tables
figures_dir: results/figures
figures:
  enabled: true
  dpi: 100
