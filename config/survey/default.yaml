# Grasp survey (thesis §4.3, Figures 11-12): `icrcage survey plan|serve|invite|export|tables`.
# plan writes <out_dir>/<name>/plan.parquet; serve runs the web app on a database (db); export
# writes one label file D_<rater>.csv per rater; tables reads the rater files of `raters`.
# The one place of the section's defaults (schema: icrcage.survey.settings.SurveySettings); see docs/survey.md.
enabled: true
kind: expert                # expert: five labels on a fixed plan (survey 2 -> D_a, D_b, D_c)
                            # volunteer: a slider 0-1 on random force-closure grasps (survey 1 -> D_V)
name: ${.kind}              # the plan's folder: <out_dir>/<name>/plan.parquet
objects: null               # null: every known object of the feature table
per_object: 100             # grasps per object (expert: high + low + middle + 3 x duplicates)
seed: 0                     # the plan's draws (a rater's order is seeded by the rater's name)
predictions: D_S            # expert plan: grasps grouped by this dataset's network (learn predict)
groups:                     # thesis: 20 high > 0.8, 20 low < 0.2, 51 middle, 9 duplicates
  high: {above: 0.8, count: 20}
  low: {below: 0.2, count: 20}
  middle: {count: 51}
  duplicates_per_group: 3   # drawn again from each group's grasps: each rater's consistency
out_dir: results/survey
db: results/survey/survey.db     # a path (SQLite, WAL) or an SQLAlchemy URL (postgresql://...)
host: 127.0.0.1
port: 8000
# Rater label files (D_<name>.csv from `icrcage survey export`) or folders of them (their D_*.csv):
# they join features.labels.files, so Tables 7 and 11, the comparisons and Figures 16-17 of the
# learning stage include them; `survey tables` adds agreement, consistency and Krippendorff's alpha.
raters: []
tables_dir: results/tables
figures_dir: results/figures
dpi: 100
