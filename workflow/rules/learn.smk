# Learning grasp quality (thesis 4.5): `icrcage learn ...`, one job per (structure, dataset) or fold.
# learn_cv: k-fold CV of one structure on one dataset; learn_ablation: the best structure without
# one feature (Table 11); learn_predict: the best structure on all rows of a dataset, predicting
# every grasp; learn_tables merges the CV results (Tables 6, 7, 11, comparisons); learn_figures
# draws every figure (Figures 17-18 and the best grasps per object, 19-40). See docs/learn.md.


# learn_tables only merges small CV results: on a cluster it runs on the submit host.
localrules:
    learn_tables,


wildcard_constraints:
    structure=r"N_[tm][0-9]+d?",
    dataset=r"[A-Za-z0-9_.+\-]+",
    feature=r"f_[A-Za-z0-9_]+",


rule learn_cv:
    input:
        table=FEATURE_FILES["table"][0],
    output:
        multiext(
            f"{LEARN_SECTION['out_dir']}/cv/{{dataset}}/{{structure}}/",
            "cv.json",
            "oof.parquet",
            "models.pt",
        ),
    log:
        "results/logs/learn/cv_{dataset}_{structure}.log",
    params:
        out=lambda wildcards, output: folder_of(output[0]),
        config=learn_overrides("train", "folds", "seed", "threads", "combinations"),
    threads: LEARN_SECTION["threads"]
    conda:
        "../envs/icrcage.yaml"
    shell:
        "icrcage learn cv --dataset {wildcards.dataset:q} --structure {wildcards.structure:q} "
        "--table {input.table:q} --out {params.out:q} {params.config:q} > {log:q} 2>&1"


rule learn_ablation:
    input:
        table=FEATURE_FILES["table"][0],
    output:
        multiext(
            f"{LEARN_SECTION['out_dir']}/ablation/{{dataset}}/without_{{feature}}/",
            "cv.json",
            "oof.parquet",
            "models.pt",
        ),
    log:
        "results/logs/learn/ablation_{dataset}_without_{feature}.log",
    params:
        out=lambda wildcards, output: folder_of(output[0]),
        structure=LEARN_SECTION["best"],
        config=learn_overrides("train", "folds", "seed", "threads", "combinations"),
    threads: LEARN_SECTION["threads"]
    conda:
        "../envs/icrcage.yaml"
    shell:
        "icrcage learn cv --dataset {wildcards.dataset:q} --structure {params.structure:q} "
        "--drop {wildcards.feature:q} --table {input.table:q} --out {params.out:q} "
        "{params.config:q} > {log:q} 2>&1"


rule learn_predict:
    input:
        table=FEATURE_FILES["table"][0],
    output:
        predictions=f"{LEARN_SECTION['out_dir']}/predictions/{{dataset}}.parquet",
        model=f"{LEARN_SECTION['out_dir']}/models/{{dataset}}.pt",
    log:
        "results/logs/learn/predict_{dataset}.log",
    params:
        config=learn_overrides("best", "train", "seed", "threads", "combinations", "predict"),
    threads: LEARN_SECTION["threads"]
    conda:
        "../envs/icrcage.yaml"
    shell:
        "icrcage learn predict --dataset {wildcards.dataset:q} --table {input.table:q} "
        "--out {output.predictions:q} --model-out {output.model:q} {params.config:q} > {log:q} 2>&1"


rule learn_tables:
    input:
        table=FEATURE_FILES["table"][0],
        cv=learn_tables_inputs(),
    output:
        tables=[
            report(f, caption="../report/learn_tables.rst", category="Chapter 4.5")
            for f in learn_table_files()
        ],
    log:
        "results/logs/learn/tables.log",
    params:
        cage="--cage" if CAGE.get("enabled", False) else "",
        config=learn_tables_overrides(),
    conda:
        "../envs/icrcage.yaml"
    shell:
        "icrcage learn tables --table {input.table:q} {params.cage} {params.config:q} > {log:q} 2>&1"


rule learn_figures:
    input:
        table=FEATURE_FILES["table"][0],
        cv=[f for st in LEARN_SECTION["structures"] for f in learn_cv_files(LEARN_SYNTHETIC, st)],
        predictions=[learn_prediction_files(d)[0] for d in LEARN_DATASETS],
        objects=FEATURE_FILES["objects"],
    output:
        summary=[
            report(f, caption="../report/learn_figures.rst", category="Chapter 4.5")
            for f in LEARN_FIGURES["summary"]
        ],
        figures=[
            report(f, caption="../report/learn_best_grasps.rst", category="Chapter 4.5")
            for f in LEARN_FIGURES["best"]
        ],
    log:
        "results/logs/learn/figures.log",
    params:
        objects=",".join(LEARN_OBJECTS),
        objects_dir=lambda wildcards, input: folder_of(input.objects[0]),
        # structures with best: the schema checks that best is one of them
        config=learn_overrides("structures", "best", "best_grasps", "figures", "figures_dir",
                               "out_dir", "datasets", "combinations"),
    conda:
        "../envs/icrcage.yaml"
    shell:
        "icrcage learn figures --table {input.table:q} --objects {params.objects:q} "
        "--objects-dir {params.objects_dir:q} {params.config:q} > {log:q} 2>&1"
