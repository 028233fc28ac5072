rule icr:
    input:
        mesh="results/meshes/{object}.ply",
    output:
        summary="results/icr/{object}/theta{theta}/{variant}/summary.json",
        element_q="results/icr/{object}/theta{theta}/{variant}/element_q.npz",
        regions="results/icr/{object}/theta{theta}/{variant}/regions.npz",
        best_icr="results/icr/{object}/theta{theta}/{variant}/best_icr.ply",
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
        " > {log:q} 2>&1"
