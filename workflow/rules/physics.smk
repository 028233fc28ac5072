# Physics-simulated grasp labels D_P (issue 13): `icrcage physics ...`, one job per object of the
# feature table (known polygons and silhouettes). Each job loads its polygon (a silhouette's from
# its image, as the features stage does) and contacts, runs K trials of a pinch, a lift and a
# shake per grasp and writes results/physics/<object>.parquet (+ fig_physics_<object>.png); the
# features rule reads the labels as label_D_P, and physics_correlations relates every feature to
# D_P. See docs/physics.md.


# physics_correlations only reads the feature table and draws: on a cluster it runs on the submit
# host.
localrules:
    physics_correlations,


rule physics:
    input:
        polygon=cage_polygon,
    output:
        table=report(
            f"{PHYSICS['out_dir']}/{{object}}.parquet",
            caption="../report/physics.rst",
            category="Physics labels",
        ),
        figures=[
            report(f, caption="../report/physics_figures.rst", category="Physics labels")
            for f in (
                [f"{PHYSICS['figures_dir']}/fig_physics_{{object}}.png"]
                if PHYSICS["figures"]["enabled"]
                else []
            )
        ],
    log:
        "results/logs/physics/{object}.log",
    params:
        config=physics_overrides,
    conda:
        "../envs/icrcage.yaml"
    shell:
        "icrcage physics object={wildcards.object:q} {params.config:q} > {log:q} 2>&1"


rule physics_correlations:
    input:
        table=FEATURE_FILES["table"][0],
    output:
        [
            report(f, caption="../report/physics_correlations.rst", category="Physics labels")
            for f in PHYSICS_CORRELATIONS
        ],
    log:
        "results/logs/physics_correlations/correlations.log",
    params:
        config=physics_correlations_overrides,
        folders=physics_correlations_folders,
    conda:
        "../envs/icrcage.yaml"
    shell:
        "icrcage physics correlations {params.config:q} {params.folders:q} > {log:q} 2>&1"
