# The grasp survey (thesis 4.3, Figures 11-12): `icrcage survey ...`. survey_plan draws the grasps
# of the survey (expert: balanced by the D_S network's predictions; volunteer: random force-closure
# grasps); survey_tables reads the rater files of survey.raters (agreement, consistency,
# Krippendorff's alpha, Figure 17 of the raters). The web app itself (`icrcage survey serve`,
# `make survey`) is run by hand, not by the DAG. See docs/survey.md.


# Both read a few small files and write small tables: on a cluster they run on the submit host.
localrules:
    survey_plan,
    survey_tables,


rule survey_plan:
    input:
        table=FEATURE_FILES["table"][0],
        predictions=survey_predictions(),
    output:
        plan=SURVEY_PLAN,
    log:
        "results/logs/survey/plan.log",
    params:
        config=survey_overrides(),
    conda:
        "../envs/icrcage.yaml"
    shell:
        "icrcage survey plan --table {input.table:q} --predictions {input.predictions:q} "
        "--out {output.plan:q} {params.config:q} > {log:q} 2>&1"


rule survey_tables:
    input:
        table=FEATURE_FILES["table"][0],
        predictions=survey_predictions(),
        raters=SURVEY_RATERS,
        duplicates=survey_duplicates(),
    output:
        tables=[
            report(f, caption="../report/survey_tables.rst", category="Chapter 4.3")
            for f in SURVEY_TABLES
        ],
    log:
        "results/logs/survey/tables.log",
    params:
        config=survey_overrides(),
    conda:
        "../envs/icrcage.yaml"
    shell:
        "icrcage survey tables --table {input.table:q} --predictions {input.predictions:q} "
        "{params.config:q} > {log:q} 2>&1"
