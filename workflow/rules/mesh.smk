rule mesh:
    input:
        mesh_inputs,
    output:
        ply="results/meshes/{object}.ply",
        stats="results/meshes/{object}.json",
    log:
        "results/logs/mesh/{object}.log",
    params:
        out=lambda wildcards, output: folder_of(output.ply),
        config=lambda wildcards: mesh_overrides(wildcards.object),
    conda:
        "../envs/icrcage.yaml"
    shell:
        "icrcage mesh object={wildcards.object:q} out={params.out:q} {params.config:q} > {log:q} 2>&1"
