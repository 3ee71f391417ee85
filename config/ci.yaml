# Tiny configuration for CI and the test suite: every rule runs, in a couple of minutes.
#   snakemake --cores 2 --configfile config/ci.yaml
# It starts from config/studies.yaml (`base:`, itself config.yaml with the three studies on): the
# keys below are all that differ. `settings` and the per-N tables replace the base's whole mapping.
base: config/studies.yaml
output_dir: results/ci
seed: 7
settings:
  v6_r4: {speed: 6.0, danger_radius: 4.0}
n_vehicles: [3, 4]
simulation: {threads: 1}
value_grid: {n_points: [31, 31, 31], threads: 1}
data:
  runs: {"3": 200, "4": 300}
  runs_per_shard: 150
training:
  mlp: {hidden_units: {"3": 8, "4": 10}, epochs: 10, batch_size: 64}
  gbm: {n_estimators: 20, max_depth: 2}
evaluation: {n_runs: 20, n_candidates: 4, n_bootstrap: 200}
protocol_study: {n_runs: 5}
three_vehicle_check: {runs: 300}
l_sweep: {sizes: [1, 2, 4], n_runs: 10}
mlflow:
  tracking_uri: sqlite:///results/ci/mlflow/mlflow.db
  experiment: safeinit-ci
selectors:
  scenes: {runs: {"3": 50, "4": 50}, runs_per_shard: 50}
  set_net: {hidden_units: 8, epochs: 3}
any_n: {train_n: [3, 4], zero_shot_n: [5], epochs: 2}
