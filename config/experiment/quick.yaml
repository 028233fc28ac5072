# @package _global_
# The paper's DAG on small inputs (a few minutes on 2 cores): sphere_s, sphere_m and banana
# remeshed to 2000 triangles, thetas 10 and 20, one repeat; chapter 4 on the five D_S objects and
# the ring, with scikit-image's horse as the unknown object (the paper's ten MPEG-7 silhouettes left out).
defaults:
  - override /mesh: quick

name: quick
icr:
  thetas: [10, 20]
  timing:
    repeats: 1
    exclusive: false   # small meshes, timings not reported: let the jobs share the cores
features:
  known: [circle, square, diamond, hConcaveSmall, vConcaveSmall, ring]
  silhouettes:
    folders: []
cage:                         # partial cages: 30 seeded grasps of the convex and the notched objects
  objects: [circle, square, hConcaveSmall, vConcaveSmall, horse]  # and a silhouette; diamond, ring: none
  grasps: 30
physics:                      # physics labels D_P: 200 seeded grasps per object, 4 trials each
  grasps: 200
  trials: 4
learn:                        # two structures, three folds, a few iterations (learning stage)
  structures: [N_t1, N_t5d]
  best: N_t5d
  folds: 3
  train:
    generations: 5
    iterations: 20
  ablation:
    features: [f_lm]
survey:                       # a small expert plan (10 grasps per object), so the app can be tried
  per_object: 10
  groups:
    high: {count: 2}
    low: {count: 2}
    middle: {count: 3}
    duplicates_per_group: 1
