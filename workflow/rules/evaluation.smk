# Step 4: learned against random choice per (setting, N, N_fixed) and tables per setting (their
# MLflow evaluation runs: tracking.smk).


def cells(setting):
    return [(n, f) for n in NS for f in range(n)]


def cell_file(setting, n, f, kind="json"):
    return f"{OUT}/evaluation/{setting}/N{n}/fixed{f}.{kind}"


localrules:
    tables,


rule evaluate_cell:
    input:
        grid=f"{OUT}/value_grids/{{setting}}.npz",
        model=lambda w: model_file(w.setting, w.n, config["evaluation"]["model"]),
    output:
        metrics=f"{OUT}/evaluation/{{setting}}/N{{n}}/fixed{{fixed}}.json",
        timing=f"{OUT}/evaluation/{{setting}}/N{{n}}/fixed{{fixed}}.timing.json",
        runs=f"{OUT}/evaluation/{{setting}}/N{{n}}/fixed{{fixed}}.npz",
    log:
        f"{OUT}/logs/evaluate/{{setting}}/N{{n}}/fixed{{fixed}}.log",
    params:
        seed=config["seed"],
        evaluation=canonical(config["evaluation"]),
        simulation=lambda w: simulation_params(w.setting),
        scenario=canonical({**config["scenario"], **config["candidates"]}),
        heading_encoding=config["features"]["heading_encoding"],
        code=code_hash(*EVAL_CODE, "online"),
    threads: config["simulation"]["threads"]
    script:
        "../scripts/evaluate_cell.py"


rule tables:
    input:
        metrics=lambda w: [cell_file(w.setting, n, f) for n, f in cells(w.setting)],
        timing=lambda w: [cell_file(w.setting, n, f, "timing.json") for n, f in cells(w.setting)],
    output:
        paper_layout=f"{OUT}/tables/{{setting}}_paper_layout.csv",
        cells=f"{OUT}/tables/{{setting}}_cells.csv",
        comparison=f"{OUT}/tables/{{setting}}_comparison.csv",
        timing=f"{OUT}/tables/{{setting}}_online_timing.csv",
    log:
        f"{OUT}/logs/tables/{{setting}}.log",
    params:
        n_vehicles=NS,
        code=code_hash("evaluation"),
    script:
        "../scripts/tables.py"
