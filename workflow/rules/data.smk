# Step 2: labelled simulations, sharded per (setting, N, shard). Run seeds derive from the config
# seed and the run index alone, so a shard's content never depends on the shard count or cores.


rule data_shard:
    input:
        grid=f"{OUT}/value_grids/{{setting}}.npz",
    output:
        shard=f"{OUT}/data/{{setting}}/N{{n}}/shard{{shard}}.parquet",
    log:
        f"{OUT}/logs/data/{{setting}}/N{{n}}/shard{{shard}}.log",
    benchmark:
        f"{OUT}/benchmarks/data/{{setting}}/N{{n}}/shard{{shard}}.tsv"
    params:
        seed=config["seed"],
        runs=shard_range,
        simulation=lambda w: simulation_params(w.setting),
        scenario=training_scenario_params(),
        grid=lambda w: grid_params(w.setting),
        code=script_code("data_shard.py"),
    threads: config["simulation"]["threads"]
    priority: 20  # all simulated data early, so training and evaluation interleave at the end
    conda:
        CONDA_ENV
    script:
        "../scripts/data_shard.py"
