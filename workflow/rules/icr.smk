rule icr:
    input:
        mesh="results/meshes/{object}.ply",
    output:
        summary="results/icr/{object}/theta{theta}/{variant}/summary.json",
        element_q="results/icr/{object}/theta{theta}/{variant}/element_q.npz",
        regions="results/icr/{object}/theta{theta}/{variant}/regions.npz",
        best_icr="results/icr/{object}/theta{theta}/{variant}/best_icr.ply",
        # the job's MLflow run, logged by rule icr_mlflow (the job never imports MLflow)
        record=ICR_RECORD,
    log:
        "results/logs/icr/{object}/theta{theta}/{variant}.log",
    params:
        backend=lambda wildcards: icr_backend(wildcards.variant),
        threads=lambda wildcards: icr_threads(wildcards.variant),
        repeats=lambda wildcards: icr_repeats(wildcards.variant),
        out=lambda wildcards, output: folder_of(output.summary),
        opening=icr_opening_option(),
    threads: lambda wildcards: icr_job_threads(wildcards.variant)
    resources:
        mem_mb=icr_mem_mb,
        gpu=icr_gpu,
        gpu_model=icr_gpu_model,
        **icr_partition(),
    conda:
        "../envs/icrcage.yaml"
    shell:
        "icrcage icr {input.mesh:q} --theta {wildcards.theta} --backend {params.backend}"
        " --threads {params.threads} --repeats {params.repeats} --out {params.out:q} {params.opening}"
        " --defer-track > {log:q} 2>&1"


# The ICR jobs' MLflow runs, logged at once from their records (icrcage.run_records): importing
# MLflow and opening the store took each job seconds, and a timed ICR job holds every core. Its
# files lie with the tables' (the report stage's folders: in a sweep, one per set of ICR jobs);
# a record already logged is not logged again.
localrules:
    icr_mlflow,


rule icr_mlflow:
    input:
        # every ICR job's record: the jobs whose summaries the tables read
        records=expand(
            ICR_RECORD,
            object=ICR_OBJECTS,
            theta=THETAS,
            variant=VARIANTS,
        ),
    output:
        index=ICR_MLFLOW_INDEX,
    log:
        "results/logs/report/icr_mlflow.log",
    conda:
        "../envs/icrcage.yaml"
    shell:
        "icrcage track {input.records:q} --index {output.index:q} > {log:q} 2>&1"
