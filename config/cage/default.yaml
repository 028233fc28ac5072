# Partial-cage sampling (thesis 3.1, its reference [51]): icrcage.cage, `icrcage cage object=NAME
# [key=value ...]`, one Snakemake job per object. Writes <out_dir>/<object>.parquet (per grasp
# i < j: raw escape statistics, score components, score) and <figures_dir>/fig2_cage_<object>.png
# (workspace, fingers, escape paths) and fig3_cage_<object>.png (score heat map on the contact-
# index plane); the feature table reads the scores as f_pc. The one place of the section's
# defaults; icrcage.cage.settings.CageSettings checks it. See docs/cage.md.
enabled: true
objects: null                 # null: every object of the feature table (known and silhouettes)
grasps: null                  # null: every grasp i < j (4,950 with 100 contacts); N: a seeded sample
seed: 0                       # per grasp with (object, i, j): OMPL, the goal sampler, physics; samples
fingers:
  radius: 0.0                 # finger discs; 0: points
  clearance: 0.5              # fingers backed off along the contact normals (object units, > 0)
resolution_fraction: 0.5      # motion resolution = this x the thinnest part of the object
thickness_floor: 0.05         # parts thinner than this x the object's radius count as this thick
                              # (silhouettes' tips; the known objects' thinnest: ring 0.071)
planning:                     # OMPL (ompl 2.0.1 Python bindings)
  planner: RRT                # RRT | RRTConnect | PRM
  queries: 4                  # K independent queries per grasp
  budget: 300                 # planner iterations per query (a state budget: deterministic)
  goal_bias: 0.05             # RRT's goal bias (null: OMPL's default)
  range: null                 # RRT/RRTConnect step, in object radii (null: OMPL's default)
  shortcut: true              # statistics on greedily shortcut paths (deterministic)
  prm_neighbours: 10          # PRM: nearest milestones joined to each new one and to the query
  prm_goal_samples: 4         # PRM: goal samples added to the query
physics:                      # pymunk
  trials: 8                   # M trials per grasp
  max_steps: 400              # step cap per trial
  dt: 0.02                    # time step
  kick_every: 10              # steps between random impulses
  kick_speed: 0.5             # speed a kick gives (object radii per unit time; rad per unit time)
  damping: 0.9                # velocity kept per unit time
  bias: [0.0, 0.0]            # constant acceleration (gravity-like), object radii per unit time^2
  friction: 0.5
  elasticity: 0.2
  point_radius: 0.02          # radius of point fingers in the simulation (object radii)
  decomposition_tolerance: 0.01  # convex decomposition tolerance (object radii)
score:
  weights: {plan: 0.3, length: 0.1, turning: 0.1, hold: 0.3, time: 0.2}
out_dir: results/cage
figures_dir: results/figures
figures:
  enabled: true
  dpi: 100
  paths: 3                    # escape paths drawn per grasp in Figure 2
progress_every: 500           # a progress line every this many grasps
