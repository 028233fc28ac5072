# Partial-cage sampling (thesis 3.1): `icrcage cage ...`, one job per object of the feature
# table (known polygons and silhouettes). Each job loads its polygon (a silhouette's from its
# image, as the features stage does) and contacts, runs the OMPL and pymunk estimators on the
# object's grasps and writes results/cage/<object>.parquet (+ Figures 2-3 of that object); the
# features rule reads the tables as the column f_pc. See docs/cage.md.


rule cage:
    input:
        polygon=cage_polygon,
    output:
        table=report(
            f"{CAGE['out_dir']}/{{object}}.parquet",
            caption="../report/cage.rst",
            category="Chapter 3",
        ),
        figures=[
            report(f, caption="../report/cage_figures.rst", category="Chapter 3")
            for f in CAGE_FIGURES
        ],
    log:
        "results/logs/cage/{object}.log",
    params:
        config=cage_overrides,
    conda:
        "../envs/icrcage.yaml"
    shell:
        "icrcage cage object={wildcards.object:q} {params.config:q} > {log:q} 2>&1"
