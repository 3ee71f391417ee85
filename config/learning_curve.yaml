# Learning curves (README "Learning curves and ablation"): paper_mlp, mlp and interaction_gbm
# trained on M = multiple x data.runs[N] runs (nested prefixes: run seeds are per run index),
# scored on the default experiment's stored evaluation cells (results/evaluation: this variant
# changes no scenario, candidate, simulation, safety or evaluation key).
# Budget: one N (4: data.runs 5000, the cheapest) and M up to 10x; interaction_gbm up to 3x. The
# committed tables were made on the shared 2-core machine at a load of 12-24, where the CPU time
# was small (a shard of 2500 runs about 2.2 CPU-s, an mlp fit 5-20 CPU-s, an interaction_gbm fit
# 20-45 CPU-s at 1x-3x) but each job got about a tenth of a core, so the wall time (about an hour)
# was the limit. The issue's 30x is `multiples: [1, 3, 10, 30]` (40 more shards per setting, about
# 3 CPU-minutes of simulation, and two fits on 120 000 runs per setting); lift max_multiple for
# interaction_gbm when a cheaper estimator lands (sklearn GradientBoostingClassifier grows about
# linearly with the rows).
#   mkdir -p results/learning_curve/value_grids && cp results/value_grids/*.npz results/learning_curve/value_grids/
#   snakemake learning_curve --cores 2 --configfile config/learning_curve.yaml
base: ../config.yaml
output_dir: results/learning_curve
protocol_study: null
three_vehicle_check: null
l_sweep: null
learning_curve:
  selectors: [paper_mlp, mlp, interaction_gbm]   # the coordinator may add the Deep Sets selector
  multiples: [1, 3, 10]
  n_vehicles: [4]
  max_multiple: {interaction_gbm: 3}
  cells: results                # the default experiment's evaluation cells
mlflow:
  tracking_uri: sqlite:///results/learning_curve/mlflow/mlflow.db
  experiment: safeinit-learning-curve
