# Learning curves (safeinit.learning_curve; README "Learning curves and ablation"): selectors
# trained on the first M = multiple x data.runs[N] runs of one larger data set (run seeds are per
# run index, so the shards and subsets nest), scored on stored evaluation cells. Active only when
# the config has a learning_curve section (config/learning_curve.yaml); target: learning_curve.
from safeinit import learning_curve as _lc

try:
    LEARNING_CURVE = _lc.curve_settings(config)
except ValueError as _error:
    sys.exit(f"Invalid configuration: {_error}")

if LEARNING_CURVE:
    _LC_PER = config["data"]["runs_per_shard"]
    _LC_CELLS = LEARNING_CURVE.get("cells") or OUT
    _LC_CAP = LEARNING_CURVE.get("max_multiple") or {}
    _LC_POINTS = [(n, name, m) for n in LEARNING_CURVE["n_vehicles"]
                  for name in LEARNING_CURVE["selectors"] for m in LEARNING_CURVE["multiples"]
                  if m <= _LC_CAP.get(name, m)]
    _LC_TOTAL = {n: max(m for n2, _, m in _LC_POINTS if n2 == n) * config["data"]["runs"][str(n)]
                 for n in LEARNING_CURVE["n_vehicles"]}

    rule learning_curve:
        input:
            [f"{OUT}/tables/{s}_learning_curve.csv" for s in SETTINGS],
            [f"{OUT}/figures/{s}/learning_curve.png" for s in SETTINGS],

    rule learning_curve_shard:
        input:
            grid=f"{OUT}/value_grids/{{setting}}.npz",
        output:
            shard=f"{OUT}/curve_data/{{setting}}/N{{n}}/shard{{shard}}.parquet",
        log:
            f"{OUT}/logs/curve_data/{{setting}}/N{{n}}/shard{{shard}}.log",
        benchmark:
            f"{OUT}/benchmarks/curve_data/{{setting}}/N{{n}}/shard{{shard}}.tsv"
        params:
            seed=config["seed"],
            runs=lambda w: list(_lc.shard_ranges(_LC_TOTAL[int(w.n)], _LC_PER)[int(w.shard)]),
            simulation=lambda w: simulation_params(w.setting),
            scenario=training_scenario_params(),  # data_shard's: nested prefixes of its shards
            grid=lambda w: grid_params(w.setting),
            code=script_code("data_shard.py"),
        threads: config["simulation"]["threads"]
        conda:
            CONDA_ENV
        script:
            "../scripts/data_shard.py"

    rule learning_curve_point:
        input:
            shards=lambda w: [f"{OUT}/curve_data/{w.setting}/N{w.n}/shard{k:03d}.parquet"
                              for k in range(_lc.shards_for(
                                  int(w.multiple) * config["data"]["runs"][w.n], _LC_PER))],
            grid=f"{OUT}/value_grids/{{setting}}.npz",
            cells=lambda w: [f"{_LC_CELLS}/evaluation/{w.setting}/N{w.n}/fixed{f}.npz"
                             for f in range(int(w.n))],
        output:
            point=f"{OUT}/learning_curve/{{setting}}/N{{n}}/{{selector}}_x{{multiple}}.json",
        log:
            f"{OUT}/logs/learning_curve/{{setting}}/N{{n}}/{{selector}}_x{{multiple}}.log",
        benchmark:
            f"{OUT}/benchmarks/learning_curve/{{setting}}/N{{n}}/{{selector}}_x{{multiple}}.tsv"
        wildcard_constraints:
            selector=r"[a-z_0-9]+",
            multiple=r"\d+",
        params:
            seed=config["seed"],
            setting=lambda w: setting_params(w.setting),
            runs=lambda w: int(w.multiple) * config["data"]["runs"][w.n],
            config=canonical({k: config[k] for k in ("training", "features", "selectors", "safety")}),
            code=script_code("learning_curve_point.py"),
        threads: config["training"]["mlp"]["torch_threads"]
        conda:
            CONDA_ENV
        script:
            "../scripts/learning_curve_point.py"

    rule learning_curve_table:
        input:
            points=lambda w: [f"{OUT}/learning_curve/{w.setting}/N{n}/{name}_x{m}.json"
                              for n, name, m in _LC_POINTS],
        output:
            table=f"{OUT}/tables/{{setting}}_learning_curve.csv",
            figure=f"{OUT}/figures/{{setting}}/learning_curve.png",
        log:
            f"{OUT}/logs/learning_curve/{{setting}}_table.log",
        benchmark:
            f"{OUT}/benchmarks/learning_curve/{{setting}}_table.tsv"
        params:
            code=script_code("learning_curve_table.py"),
        threads: 1
        conda:
            CONDA_ENV
        script:
            "../scripts/learning_curve_table.py"
