# ICR stage: results/icr/<object>/theta<theta>/<variant>/{summary.json,element_q.npz,best_icr.ply}.
thetas: [10, 15, 20]        # friction-cone half angles in degrees, each in (0, 90); one folder each
backend: cpu                # main variant's backend (reference | cpu | cuda | auto); figures use the main variant
threads: 2                  # main variant's threads (>= 1); the main variant is "<backend>-t<threads>"
objects: null               # objects to run; null = every object of the mesh section
timing:
  backends: [reference-t1, cpu-t1, cpu-t2]  # variants "<backend>-t<threads>" timed for the tables (+ cuda-t1: the cuda column)
  repeats: 3                # runs per variant; summary.json keeps the median times
  exclusive: true           # run locally, a timed job reserves every core (nothing else runs beside it)
  # ... except these variants: one reference run takes 10-45 s on a ~20k mesh (857 s for all
  # objects and thetas), so one run each keeps the paper pipeline within the hour;
  # benchmarks/icr_backends.py takes medians of 3 of every variant.
  repeats_by_variant: {reference-t1: 1}
figure_theta: 20            # theta of figures 8 and 9; one of `thetas`
max_opening: null           # the hand's opening (mesh units): pairs of triangles whose centroids lie farther apart never form an ICR; null = no limit
out_dir: results/icr        # `icrcage icr [key=value ...]` writes here; tables and figures read it (the Snakefile names its own paths)
