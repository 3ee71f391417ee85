# safeinit: the paper's full experiment (Shih, Rai, El Ghaoui) with the defaults of docs/method.md.
# Every key is validated against workflow/schemas/config.schema.yaml before any job starts.
# Units: metres, seconds, radians.

seed: 2021                      # root of every random draw (numpy SeedSequence)
output_dir: results                # every output lands under this folder

settings:                       # one value grid, data set and model family per setting
  v6_r4: {speed: 6.0, danger_radius: 4.0}
  v5_r5: {speed: 5.0, danger_radius: 5.0}
n_vehicles: [4, 5, 6]           # N of the experiments

vehicle:
  max_turn_rate: 1.0            # w_max, rad/s
  goal_radius: 1.0              # a vehicle within this distance of its goal has arrived
  heading_gain: 5.0             # k_h of the goal controller w = w_max sat(k_h * heading error)

simulation:
  dt: 0.1                       # s, zero-order hold, exact Dubins arcs
  t_max: 40.0                   # s; a vehicle still flying then is a timeout
  threads: 1                    # numba threads of the batch simulator (results never depend on it); 1: two jobs at once on --cores 2 keep both cores busier than one job on two threads

value_grid:
  x_range: [-25.0, 25.0]        # relative position domain (m); [-20, 20] is too tight head-on
  y_range: [-25.0, 25.0]
  n_points: [101, 101, 101]     # grid points in x, y, psi (psi periodic on [-pi, pi))
  spatial_scheme: eno2          # eno2 | weno5 upwind derivatives
  time_scheme: tvd_rk2          # tvd_rk2 | tvd_rk3
  cfl: 0.8                      # Courant number of the local Lax-Friedrichs scheme
  tolerance: 1.0e-3             # converged when max |V(t) - V(t - residual_window)| < tolerance
  residual_window: 1.0          # s of simulated time
  time_limit: 40.0              # s of simulated time; fail loudly if not converged by then
  threads: 1                    # numba threads of the solver (two grids solve at once on --cores 2)

safety:
  controller: assignment        # assignment | lowest_value | goal_only
  threshold: [1.5]              # conflict when min(V_ij, V_ji) <= level; several levels weigh danger
  objective_order: keep_first   # keep_first: cover > keep partner > low-value direction > indices
                                # value_first: cover > low-value direction > keep (shows the swap failure)
  prefer_positive_avoider: false  # right after coverage, prefer avoiders with V > 0 against their partner

scenario:
  base_radius: 10.0             # nominal start circle radius = base + per_vehicle * (N - 3)
  radius_per_vehicle: 2.0
  origin_jitter_xy: 1.0         # uniform +- jitter of the original proposed start (m)
  origin_jitter_heading: 0.3141592653589793   # +- pi/10 (protocol jittered only)
  protocol: region              # region | jittered | box_jitter (docs/method.md, "Evaluation protocol")

candidates:
  box_xy: 3.0                   # |dx|, |dy| <= box_xy around the original start
  box_heading: 0.6283185307179586   # |dth| <= pi/5

data:
  runs: {"4": 5000, "5": 10000, "6": 10000}   # M simulations per setting and N
  runs_per_shard: 2500          # shard size; a run's result never depends on it

features:
  heading_encoding: cos_sin     # cos_sin (cos th, sin th), 6N | raw (th), 5N
  reference: midway             # midway (polar angle pi/N) | twelve_oclock; paper-literal: twelve_oclock + raw

training:
  models: [mlp, logistic, gbm]  # mlp is the paper's network; the others are scikit-learn baselines
  validation_fraction: 0.2
  mlp:
    hidden_units: {"4": 10, "5": 15, "6": 20}
    learning_rate: 0.01
    epochs: 60
    batch_size: 128
    torch_threads: 1            # fixed so that a retrain is bit-identical
  logistic:
    C: 1.0
  gbm:
    n_estimators: 200
    max_depth: 3
    learning_rate: 0.1

evaluation:
  model: mlp                    # which trained model chooses the candidate
  n_runs: 200                   # N_runs per (setting, N, N_fixed)
  n_candidates: 10              # L candidate start sets per run
  n_bootstrap: 2000             # bootstrap resamples for the N_col interval
  confidence: 0.95

# The studies beyond the paper's experiment are off here (null) and on in config/studies.yaml,
# which builds them on top of this run: snakemake --cores 2 --configfile config/studies.yaml
protocol_study: null            # expected-random p_s per reading beside the paper's random rows

selectors:                      # other choices among the stored candidates (docs/method.md, "Selectors")
  learned: [paper_mlp, mlp, logistic, gbm, interaction_gbm, set_net]
  paper_mlp: {reference: twelve_oclock, heading_encoding: raw, augment: []}   # paper-literal map; network: training.mlp
  interaction:
    meet_radius_factor: 1.5     # meeting: predicted closest approach below 1.5 R_c
    meet_window: 6.0            # ... within 6 s on the goal-directed paths [s]
    heading_horizon: 3.0        # straight path along the start heading [s]
    value_clip: 30.0            # pair values clipped to this [m]
  interaction_gbm:              # HistGradientBoostingClassifier on the interaction features
    max_iter: 200
    learning_rate: 0.05
    max_leaf_nodes: 15
    l2_regularization: 0.0
    augment: []                 # symmetry augmentation: [rotate | rotate_exact | mirror] (safeinit.datasets.augmentation)
  scenes:                       # scene data: runs drawn as in evaluation, every candidate simulated
    runs: {"4": 2000, "5": 2000, "6": 2000}   # scenes per N (x evaluation.n_candidates simulations)
    runs_per_shard: 1000
  set_net:                      # permutation-invariant network with a ranking loss (safeinit.models.set_network)
    hidden_units: 24            # 24 hidden, 16-wide edge messages: the closure of 32/32 at 70% of its online time
    edge_units: 16              # width of the edge messages (null: hidden_units)
    edge_layers: 2              # layers of the edge MLP (1 or 2)
    loss: pointwise             # listwise | pairwise | pointwise (best on held-out training scenes)
    bce_weight: 1.0             # + this x binary cross-entropy
    learning_rate: 0.003
    weight_decay: 0.0
    epochs: 15
    batch_scenes: 32
    training_runs: true         # + every run of the N's training shards (data.runs; pointwise loss)
    augment: [mirror]           # + the mirror image of every training row (docs/method.md 12b)
  hybrid_base: set_net          # hybrid_k: top k of this selector (the best learned one), then rollout of those k
  hybrid_k: [2, 3]
  timing_runs: 5                # runs per cell re-simulated to time rollout

any_n:                          # one set network for any team size (docs/method.md, "One selector for any N")
  train_n: [4, 5, 6]            # set_net_any trains on the pooled scenes of these N (selectors.scenes)
  scenes: 2000                  # scenes of a train_n N that selectors.scenes.runs does not list
  zero_shot_n: []               # zero-shot cells (N = 11, 12) are config/large_n.yaml's
  compare: [set_net, paper_mlp, interaction_gbm]   # per-N selectors scored beside it
  training_runs: true           # + every run of the training shards (data.runs) of these N (pointwise loss)
  augment: [mirror]             # + the mirror image of every training row (exact: docs/method.md)
  epochs: 16                    # passes over the pooled training rows

mlflow:
  tracking_uri: sqlite:///results/mlflow/mlflow.db
  experiment: safeinit

three_vehicle_check: null       # the controller's three-vehicle guarantee (config/studies.yaml)
l_sweep: null                   # p_s against the number of candidates L (config/studies.yaml)

learning_curve: null            # the learning curves are the variant config/learning_curve.yaml
robust: null                    # selectors under model mismatch are the variant config/robust.yaml
