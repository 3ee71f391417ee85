# config/ci.yaml as it was written out in full (every key restated) before it became a `base:`
# variant of config.yaml, with the keys added since (protocol, feature reference, protocol study,
# three-vehicle check, L sweep, the selectors' scene data and set network);
# tests/pipeline/test_config.py checks that both give the same validated config.
output_dir: results/ci
seed: 7
settings:
  v6_r4: {speed: 6.0, danger_radius: 4.0}
n_vehicles: [3, 4]
vehicle: {max_turn_rate: 1.0, goal_radius: 1.0, heading_gain: 5.0}
simulation: {dt: 0.1, t_max: 40.0, threads: 1}
value_grid:
  x_range: [-25.0, 25.0]
  y_range: [-25.0, 25.0]
  n_points: [31, 31, 31]
  spatial_scheme: eno2
  time_scheme: tvd_rk2
  cfl: 0.8
  tolerance: 1.0e-3
  residual_window: 1.0
  time_limit: 40.0
  threads: 1
safety:
  controller: assignment
  threshold: [1.5]
  objective_order: keep_first
  prefer_positive_avoider: false
scenario: {base_radius: 10.0, radius_per_vehicle: 2.0, origin_jitter_xy: 1.0,
           origin_jitter_heading: 0.3141592653589793, protocol: region}
candidates: {box_xy: 3.0, box_heading: 0.6283185307179586}
data:
  runs: {"3": 200, "4": 300}
  runs_per_shard: 150
features: {heading_encoding: cos_sin, reference: midway}
training:
  models: [mlp, logistic, gbm]
  validation_fraction: 0.2
  mlp:
    hidden_units: {"3": 8, "4": 10}
    learning_rate: 0.01
    epochs: 10
    batch_size: 64
    torch_threads: 1
  logistic: {C: 1.0}
  gbm: {n_estimators: 20, max_depth: 2, learning_rate: 0.1}
evaluation:
  model: mlp
  n_runs: 20
  n_candidates: 4
  n_bootstrap: 200
  confidence: 0.95
protocol_study: {n_runs: 5, protocols: [region, jittered, box_jitter]}
three_vehicle_check:
  runs: 300
  start_value_above: 1.5
  confidence: 0.95
  variants:
    default: {description: "the configured controller"}
    prefer_positive:
      description: "prefer avoiders with V > 0 against their partner"
      safety: {prefer_positive_avoider: true}
    levels:
      description: "safety levels (1.5, 3.0)"
      safety: {threshold: [1.5, 3.0]}
    levels_prefer_positive:
      description: "safety levels (1.5, 3.0) and prefer_positive_avoider"
      safety: {threshold: [1.5, 3.0], prefer_positive_avoider: true}
    dt_005_prefer_positive:
      description: "time step 0.05 s and prefer_positive_avoider"
      safety: {prefer_positive_avoider: true}
      simulation: {dt: 0.05}
l_sweep: {sizes: [1, 2, 4], n_runs: 10}
mlflow:
  tracking_uri: sqlite:///results/ci/mlflow/mlflow.db
  experiment: safeinit-ci
selectors:
  scenes: {runs: {"3": 50, "4": 50}, runs_per_shard: 50}
  set_net: {hidden_units: 8, epochs: 3}
# added with the any_n section (ci.yaml turns it on at tiny size)
any_n: {train_n: [3, 4], scenes: 2000, zero_shot_n: [5], compare: [set_net, paper_mlp, interaction_gbm], epochs: 2}
