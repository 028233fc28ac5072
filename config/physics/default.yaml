# Physics-simulated grasp labels D_P (issue 13): icrcage.physics, `icrcage physics object=NAME
# [key=value ...]`, one Snakemake job per object of the feature table (known and silhouettes).
# Per grasp, K trials of a pinch (pymunk), a lift (soft-finger criterion in closed form) and a
# shake (pymunk); D_P = the share of trials that hold. Writes <out_dir>/<object>.parquet and
# <figures_dir>/fig_physics_<object>.png; the feature table reads the labels as label_D_P.
# Units: object units read as mm, grams, newtons, seconds. The one place of the section's
# defaults; icrcage.physics.settings.PhysicsSettings checks it. See docs/physics.md.
enabled: true
objects: null               # null: every object of the feature table (features.known + silhouettes)
grasps: null                # null: every grasp i < j (4,950 with 100 contacts); N: a seeded sample
seed: 0                     # per grasp: a generator seeded by (seed, object, i, j)
trials: 16                  # K trials per grasp; D_P = successes / K
density: 0.02               # g per square unit of the top view (1 g/cm^3, 20 mm thick)
force: 0.5                  # squeeze force F (N)
friction: null              # mu; null: tan(features.theta_deg) (20 deg: 0.364)
noise: 0.03                 # sigma of the placement error along the boundary, x R_O (object radius)
tolerance: 0.05             # held: the object's pose relative to the fingers within this x R_O
fingers:
  radius: 1.5               # fingertip discs (object units)
  clearance: 1.0            # each finger starts this far out along the finger axis (> 0)
  patch_radius: 2.0         # soft-finger contact patch: torsional friction arm 2/3 of it
  mass_ratio: 0.5           # the closing finger's mass / the object's (pymunk's iterative solver
                            # lets held objects creep when the masses differ by much more)
time_step: 0.001            # s (1 ms)
iterations: 10              # pymunk solver iterations
squeeze:
  steps: 30                 # steps of the squeeze (the closing finger travels 2 x clearance)
  speed: 0.1                # largest closing speed (m/s)
  damping: 0.8              # velocity kept per ms while the object lies on the table (its friction)
shake:
  segments: 2               # accelerate-then-brake segments, each its own seeded direction
  duration: 0.04            # s per segment (half accelerating, half braking)
  amplitude: 10.0           # linear acceleration (m/s^2), direction uniform
  angular_amplitude: 200.0  # angular acceleration (rad/s^2), uniform in [-1, 1] x this
  check_every: 10           # steps between the "still held?" checks (lost trials stop early)
decomposition_tolerance: 0.01  # convex pieces of the polygon (x R_O)
out_dir: results/physics
tables_dir: results/tables   # physics_correlations.{csv,md}: Spearman of every feature with D_P
figures_dir: results/figures
figures:
  enabled: true
  dpi: 100
  grasps: 3                 # grasps drawn (best, median, worst by D_P), a few trials each
  trials: 4
correlations:
  bins: 10                  # fig_dp_binned: D_P's mean per bin of f_pc and f_is
progress_every: 500         # a progress line every this many grasps
