# The protocol study (docs/method.md, "Evaluation protocol"): the exact expected-random p_s of
# every cell under each reading of scenario.protocol, beside the paper's random rows. No model:
# it needs only the value grids. One job per (setting, reading), then one table and one figure.


wildcard_constraints:
    protocol="region|jittered|box_jitter",


localrules:
    protocol_study,
    fig_protocol_study,


rule protocol_study_part:
    input:
        grid=f"{OUT}/value_grids/{{setting}}.npz",
    output:
        part=f"{OUT}/protocol_study/{{setting}}/{{protocol}}.csv",
    log:
        f"{OUT}/logs/protocol_study/{{setting}}/{{protocol}}.log",
    benchmark:
        f"{OUT}/benchmarks/protocol_study/{{setting}}/{{protocol}}.tsv"
    params:
        seed=config["seed"],
        n_vehicles=NS,
        n_runs=PROTOCOL_STUDY["n_runs"],
        n_candidates=config["evaluation"]["n_candidates"],
        simulation=lambda w: simulation_params(w.setting),
        scenario=scenario_params(),
        grid=lambda w: grid_params(w.setting),
        code=script_code("protocol_study.py"),
    threads: config["simulation"]["threads"]
    conda:
        CONDA_ENV
    script:
        "../scripts/protocol_study.py"


rule protocol_study:
    input:
        parts=expand(f"{OUT}/protocol_study/{{setting}}/{{protocol}}.csv", setting=SETTINGS,
                     protocol=PROTOCOL_STUDY["protocols"]),
    output:
        table=f"{OUT}/tables/protocol_study.csv",
        summary=f"{OUT}/tables/protocol_study_summary.csv",
    log:
        f"{OUT}/logs/protocol_study/tables.log",
    benchmark:
        f"{OUT}/benchmarks/protocol_study/tables.tsv"
    params:
        code=script_code("protocol_study.py"),
    conda:
        CONDA_ENV
    script:
        "../scripts/protocol_study.py"


rule fig_protocol_study:
    input:
        table=rules.protocol_study.output.table,
    output:
        report(f"{OUT}/figures/protocol_study.png", caption="../report/protocol_study.rst",
               category="Evaluation", subcategory="protocol study",
               labels={"setting": "all", "N": "all", "kind": "protocol study"}),
    log:
        f"{OUT}/logs/figures/protocol_study.log",
    benchmark:
        f"{OUT}/benchmarks/fig_protocol_study.tsv"
    params:
        default_protocol=config["scenario"]["protocol"],
        n_vehicles=NS,
        code=script_code("protocol_study.py"),
    conda:
        CONDA_ENV
    script:
        "../scripts/protocol_study.py"
