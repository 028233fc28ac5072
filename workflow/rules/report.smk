# The tables only read small JSON files, the paper's index small tables and file names: on a
# cluster they run on the submit host, not as jobs.
localrules:
    tables,
    paper,


rule tables:
    input:
        summaries=icr_summaries(),
        meshes=expand("results/meshes/{object}.json", object=ICR_OBJECTS),
    output:
        table1_csv=report(
            "results/tables/table1.csv", caption="../report/table1.rst", category="Tables"
        ),
        table1_md="results/tables/table1.md",
        table2_csv=report(
            "results/tables/table2.csv", caption="../report/table2.rst", category="Tables"
        ),
        table2_md="results/tables/table2.md",
    log:
        "results/logs/report/tables.log",
    params:
        summaries=lambda wildcards, input: icr_root(input),
        meshes=lambda wildcards, input: folder_of(input.meshes[0]),
        out=lambda wildcards, output: folder_of(output.table1_csv),
        config=tables_overrides(),
    conda:
        "../envs/icrcage.yaml"
    shell:
        "icrcage tables --summaries {params.summaries:q} --meshes {params.meshes:q}"
        " --out {params.out:q} {params.config:q}"
        " > {log:q} 2>&1"


rule figures:
    input:
        mesh="results/meshes/{object}.ply",
        summary=f"results/icr/{{object}}/theta{FIGURE_THETA}/{MAIN_VARIANT}/summary.json",
        element_q=f"results/icr/{{object}}/theta{FIGURE_THETA}/{MAIN_VARIANT}/element_q.npz",
        regions=f"results/icr/{{object}}/theta{FIGURE_THETA}/{MAIN_VARIANT}/regions.npz",
        best_icr=f"results/icr/{{object}}/theta{FIGURE_THETA}/{MAIN_VARIANT}/best_icr.ply",
    output:
        fig8=report(
            "results/figures/fig8_{object}.png",
            caption="../report/fig8.rst",
            category="Figures",
            subcategory="{object}",
        ),
        fig9=report(
            "results/figures/fig9_{object}.png",
            caption="../report/fig9.rst",
            category="Figures",
            subcategory="{object}",
        ),
    log:
        "results/logs/report/figures_{object}.log",
    params:
        icr=lambda wildcards, input: folder_of(input.summary),
        out=lambda wildcards, output: folder_of(output.fig8),
        config=figures_overrides(),
    conda:
        "../envs/icrcage.yaml"
    shell:
        "icrcage figures --object {wildcards.object:q} --mesh {input.mesh:q} --icr {params.icr:q}"
        " --out {params.out:q} {params.config:q} > {log:q} 2>&1"


# The paper's index: every thesis table and figure of this run, its status, and the published
# values beside it (icrcage.report.paper); it reads what every stage made, computes nothing.
rule paper:
    input:
        tables=expand("results/tables/table{n}.csv", n=[1, 2]),
        figures=expand("results/figures/fig{n}_{object}.png", n=[8, 9], object=FIGURE_OBJECTS),
        stages=stage_outputs(),
    output:
        csv=report(PAPER_FILES[0], caption="../report/paper.rst", category="Paper"),
        md=PAPER_FILES[1],
    log:
        "results/logs/paper/paper.log",
    params:
        out=lambda wildcards, output: icfg.to_overrides(
            "report", {"paper_dir": folder_of(output.csv)}
        ),
        config=paper_overrides,
    conda:
        "../envs/icrcage.yaml"
    shell:
        "icrcage report {params.out:q} {params.config:q} > {log:q} 2>&1"
