rule features:
    input:
        FEATURE_INPUTS,
        cage=CAGE_FILES["tables"],
        physics=PHYSICS_FILES["tables"],
    output:
        table=report(
            FEATURE_FILES["table"][0], caption="../report/features.rst", category="Chapter 4"
        ),
        datasets=FEATURE_FILES["datasets"],
        objects=FEATURE_FILES["objects"],
        figures=[
            report(f, caption="../report/features_figures.rst", category="Chapter 4")
            for f in FEATURE_FILES["figures"]
        ],
    log:
        "results/logs/features/features.log",
    params:
        config=features_overrides(),
        cage=features_cage_overrides(),
    conda:
        "../envs/icrcage.yaml"
    shell:
        "icrcage features {params.config:q} {params.cage:q} > {log:q} 2>&1"
