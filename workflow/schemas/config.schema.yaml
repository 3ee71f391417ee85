$schema: "https://json-schema.org/draft/2020-12/schema"
description: safeinit pipeline configuration (see README, "Configuration")
# Every key has a `description` (units in brackets); every key with a value of its own also has a
# `default`, its value in config.yaml (a group of keys such as `vehicle` has only a description: its
# default is that of its keys). tests/pipeline/test_config.py checks both. The README's key table is printed
# from this file: python -m safeinit.pipeline.config_doc
type: object
additionalProperties: false
required: [output_dir, seed, settings, n_vehicles, vehicle, simulation, value_grid, safety, scenario,
           candidates, data, features, training, evaluation, mlflow]
$defs:
  positive: {type: number, exclusiveMinimum: 0}
  nonneg: {type: number, minimum: 0}
  per_n_int:
    type: object
    propertyNames: {pattern: "^[0-9]+$"}
    additionalProperties: {type: integer, minimum: 1}
  range:
    type: array
    items: {type: number}
    minItems: 2
    maxItems: 2
properties:
  output_dir:
    type: string
    minLength: 1
    description: folder every output lands under
    default: results
  seed:
    type: integer
    minimum: 0
    description: root of every random draw (numpy SeedSequence, keyed per stage, setting, N, run)
    default: 2021
  settings:
    type: object
    minProperties: 1
    propertyNames: {pattern: "^[A-Za-z0-9_]+$"}
    description: one value grid, data set and model family per named setting (a variant's settings replace the base's)
    default: {v6_r4: {speed: 6.0, danger_radius: 4.0}, v5_r5: {speed: 5.0, danger_radius: 5.0}}
    additionalProperties:
      type: object
      additionalProperties: false
      required: [speed, danger_radius]
      properties:
        speed:
          $ref: "#/$defs/positive"
          description: vehicle speed v [m/s]
        danger_radius:
          $ref: "#/$defs/positive"
          description: danger radius R_c; closer than this is a violation [m]
  n_vehicles:
    type: array
    minItems: 1
    uniqueItems: true
    items: {type: integer, minimum: 2, maximum: 12}
    description: N of the experiments
    default: [4, 5, 6]
  vehicle:
    type: object
    additionalProperties: false
    required: [max_turn_rate, goal_radius, heading_gain]
    description: the Dubins vehicles
    properties:
      max_turn_rate:
        $ref: "#/$defs/positive"
        description: w_max [rad/s]
        default: 1.0
      goal_radius:
        $ref: "#/$defs/positive"
        description: a vehicle this close to its goal has arrived and leaves [m]
        default: 1.0
      heading_gain:
        $ref: "#/$defs/positive"
        description: k_h of the goal controller w = w_max sat(k_h * heading error)
        default: 5.0
  simulation:
    type: object
    additionalProperties: false
    required: [dt, t_max, threads]
    description: the batch simulator
    properties:
      dt:
        $ref: "#/$defs/positive"
        description: time step; zero-order hold, exact Dubins arcs [s]
        default: 0.1
      t_max:
        $ref: "#/$defs/positive"
        description: horizon; a vehicle still flying then is a timeout [s]
        default: 40.0
      threads:
        type: integer
        minimum: 1
        description: numba threads of the simulator (results never depend on it); 1 by default, so that Snakemake runs one single-threaded job per core (job-level parallelism keeps the cores busier than threads within a job)
        default: 1
      disturbance:
        type: [object, "null"]
        additionalProperties: false
        default: null
        description: "model mismatch of the simulated vehicles (docs/method.md, Model mismatch); left out or null: none, the nominal simulation. A named level expands to explicit numbers (table below), explicit keys win over them; every draw comes from the run's own seed, the same for all candidates of a run"
        properties:
          level:
            enum: [none, low, medium, high]
            description: named level of every model at once (its numbers in safeinit.core.mismatch.DISTURBANCE_LEVELS)
            default: none
          turn_rate:
            type: [object, "null"]
            additionalProperties: false
            description: "turn-rate disturbance: applied turn = commanded + d(t), |d| <= d_max, constant over a step"
            properties:
              model:
                enum: [none, uniform, ou]
                description: "uniform: i.i.d. per step on [-d_max, d_max]; ou: Ornstein-Uhlenbeck of standard deviation d_max / 2, clipped to d_max"
                x-default: "the level's"
              d_max:
                $ref: "#/$defs/nonneg"
                description: bound of the disturbance; below vehicle.max_turn_rate [rad/s]
                x-default: "the level's"
              correlation_time:
                $ref: "#/$defs/positive"
                description: correlation time of the ou model [s]
                x-default: "the level's"
          speed:
            type: [object, "null"]
            additionalProperties: false
            description: "speed mismatch: vehicle i flies at v (1 + e_i), e_i uniform on [-e_max, e_max], fixed per run"
            properties:
              e_max:
                type: number
                minimum: 0
                exclusiveMaximum: 1
                description: bound of the relative speed error
                x-default: "the level's"
          sensing:
            type: [object, "null"]
            additionalProperties: false
            description: "sensing noise: the controller sees the other vehicles' states with Gaussian noise drawn every step; vehicles fly, and are judged on, their true states"
            properties:
              sigma_xy:
                $ref: "#/$defs/nonneg"
                description: standard deviation of each position coordinate [m]
                x-default: "the level's"
              sigma_heading:
                $ref: "#/$defs/nonneg"
                description: standard deviation of the heading [rad]
                x-default: "the level's"
          delay_steps:
            type: integer
            minimum: 0
            maximum: 2
            description: actuation delay; a command acts this many steps late (zero turn until the first command arrives)
            x-default: "the level's"
          adversarial:
            type: boolean
            description: "the turn disturbance is the worst case of size d_max against each vehicle's lowest-value pair (from the value grid's gradient) instead of a draw: a test of the guarantee, not a realistic model"
            default: false
  value_grid:
    type: object
    additionalProperties: false
    required: [x_range, y_range, n_points, spatial_scheme, time_scheme, cfl, tolerance,
               residual_window, time_limit, threads]
    description: the pairwise HJ value function and its solver
    properties:
      x_range:
        $ref: "#/$defs/range"
        description: relative-position domain in x; must contain the danger disk [m]
        default: [-25.0, 25.0]
      y_range:
        $ref: "#/$defs/range"
        description: relative-position domain in y [m]
        default: [-25.0, 25.0]
      n_points:
        type: array
        minItems: 3
        maxItems: 3
        items: {type: integer, minimum: 3}
        description: grid nodes in x, y, psi (psi periodic on [-pi, pi))
        default: [101, 101, 101]
      spatial_scheme:
        enum: [eno2, weno5]
        description: upwind derivatives, eno2 or weno5
        default: eno2
      time_scheme:
        enum: [tvd_rk2, tvd_rk3]
        description: TVD Runge-Kutta time stepping, tvd_rk2 or tvd_rk3
        default: tvd_rk2
      cfl:
        type: number
        exclusiveMinimum: 0
        maximum: 1
        description: Courant number of the local Lax-Friedrichs scheme
        default: 0.8
      tolerance:
        $ref: "#/$defs/positive"
        description: converged when the largest change of V over residual_window is below this [m]
        default: 1.0e-3
      residual_window:
        $ref: "#/$defs/positive"
        description: simulated time over which the convergence residual is taken [s]
        default: 1.0
      time_limit:
        $ref: "#/$defs/positive"
        description: simulated time after which an unconverged solve fails [s]
        default: 40.0
      threads:
        type: integer
        minimum: 1
        description: numba threads of the solver (the grid never depends on it); 1 by default, so that the settings' grids solve at once on --cores 2
        default: 1
      disturbance:
        type: object
        additionalProperties: false
        description: bounded disturbance on both cars of every pair, solved into a robust grid (docs/method.md, "Robust grid"); zero is the nominal grid, solved exactly as without the key
        properties:
          turn_rate:
            $ref: "#/$defs/nonneg"
            description: d_max, the bound of |d| added to each car's turn rate; below vehicle.max_turn_rate, which keeps the avoider some authority [rad/s]
            default: 0.0
  safety:
    type: object
    additionalProperties: false
    required: [controller, threshold, objective_order, prefer_positive_avoider]
    description: the safety-aware controller
    properties:
      controller:
        enum: [assignment, lowest_value, goal_only]
        description: assignment (the integer program), lowest_value (each avoids its lowest-value neighbour) or goal_only
        default: assignment
      threshold:
        oneOf:
          - {$ref: "#/$defs/positive"}
          - type: array
            minItems: 1
            uniqueItems: true
            items: {$ref: "#/$defs/positive"}
        description: conflict when min(V_ij, V_ji) <= level; several levels weigh more dangerous pairs more [m]
        default: [1.5]
      objective_order:
        enum: [keep_first, value_first]
        description: "lexicographic order of the program: keep_first is cover > keep last partner > lower-value direction; value_first swaps the last two"
        default: keep_first
      prefer_positive_avoider:
        type: boolean
        description: right after coverage, prefer avoiders with positive value against their partner
        default: false
  scenario:
    type: object
    additionalProperties: false
    required: [base_radius, radius_per_vehicle, origin_jitter_xy, origin_jitter_heading]
    description: the original proposed starts
    properties:
      base_radius:
        $ref: "#/$defs/positive"
        description: nominal start circle radius is base_radius + radius_per_vehicle (N - 3) [m]
        default: 10.0
      radius_per_vehicle:
        $ref: "#/$defs/nonneg"
        description: growth of the start circle radius per vehicle beyond three [m]
        default: 2.0
      origin_jitter_xy:
        $ref: "#/$defs/nonneg"
        description: uniform +- jitter of the proposed start's position around its slot, used by protocol jittered only [m]
        default: 1.0
      origin_jitter_heading:
        type: number
        minimum: 0
        maximum: 3.141592653589793
        description: uniform +- jitter of the proposed start's heading, pi/10, used by protocol jittered only [rad]
        default: 0.3141592653589793
      protocol:
        enum: [region, jittered, box_jitter]
        default: region
        description: >-
          reading of the evaluation protocol (docs/method.md, "Evaluation protocol"): region =
          proposed start uniform in the box around the slot, candidates in the box around the
          slot; jittered = proposed start slot + origin jitter, candidates in the box around it;
          box_jitter = proposed start uniform in the box around the slot, candidates in the box
          around it. Training data are region draws in every reading.
  candidates:
    type: object
    additionalProperties: false
    required: [box_xy, box_heading]
    description: the neighbourhood box candidates are drawn from
    properties:
      box_xy:
        $ref: "#/$defs/nonneg"
        description: "|dx|, |dy| <= box_xy around a movable vehicle's original start [m]"
        default: 3.0
      box_heading:
        type: number
        minimum: 0
        maximum: 3.141592653589793
        description: "|dth| <= box_heading, pi/5 [rad]"
        default: 0.6283185307179586
  data:
    type: object
    additionalProperties: false
    required: [runs, runs_per_shard]
    description: the training simulations
    properties:
      runs:
        $ref: "#/$defs/per_n_int"
        description: simulations M per setting and N, keyed by N (a variant's table replaces the base's)
        default: {"4": 5000, "5": 10000, "6": 10000}
      runs_per_shard:
        type: integer
        minimum: 1
        description: shard size, one job each; a run's result never depends on it
        default: 2500
  features:
    type: object
    additionalProperties: false
    required: [heading_encoding]
    description: the classifier's input
    properties:
      heading_encoding:
        enum: [raw, cos_sin]
        default: cos_sin
        description: heading as (cos th, sin th), 6N features, or raw th (5N, paper-literal)
      reference:
        enum: [midway, twelve_oclock]
        default: midway
        description: >-
          direction the counter-clockwise order starts from: midway = polar angle pi/N, between
          slot 0 and slot 1 (no start can cross it); twelve_oclock = the paper's example
  training:
    type: object
    additionalProperties: false
    required: [models, validation_fraction, mlp, logistic, gbm]
    description: the classifiers of success
    properties:
      models:
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [mlp, logistic, gbm]}
        description: models trained per (setting, N); mlp is the paper's network, the others scikit-learn baselines
        default: [mlp, logistic, gbm]
      validation_fraction:
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        description: held-out share of the data set
        default: 0.2
      mlp:
        type: object
        additionalProperties: false
        required: [hidden_units, learning_rate, epochs, batch_size, torch_threads]
        description: the paper's network
        properties:
          hidden_units:
            $ref: "#/$defs/per_n_int"
            description: hidden layer width, keyed by N (a variant's table replaces the base's)
            default: {"4": 10, "5": 15, "6": 20}
          learning_rate:
            $ref: "#/$defs/positive"
            description: Adam learning rate
            default: 0.01
          epochs:
            type: integer
            minimum: 1
            description: passes over the training set
            default: 60
          batch_size:
            type: integer
            minimum: 1
            description: minibatch size
            default: 128
          torch_threads:
            type: integer
            minimum: 1
            description: torch threads, fixed so that a retrain is bit-identical
            default: 1
      logistic:
        type: object
        additionalProperties: false
        required: [C]
        description: the logistic-regression baseline
        properties:
          C:
            $ref: "#/$defs/positive"
            description: inverse regularisation strength
            default: 1.0
      gbm:
        type: object
        additionalProperties: false
        required: [n_estimators, max_depth, learning_rate]
        description: the gradient-boosting baseline
        properties:
          n_estimators:
            type: integer
            minimum: 1
            description: number of trees
            default: 200
          max_depth:
            type: integer
            minimum: 1
            description: depth of each tree
            default: 3
          learning_rate:
            $ref: "#/$defs/positive"
            description: shrinkage
            default: 0.1
  evaluation:
    type: object
    additionalProperties: false
    required: [model, n_runs, n_candidates, n_bootstrap, confidence]
    description: learned versus random choice among candidates
    properties:
      model:
        enum: [mlp, logistic, gbm]
        description: the trained classifier that chooses the candidate (must be in training.models)
        default: mlp
      n_runs:
        type: integer
        minimum: 1
        description: N_runs per (setting, N, N_fixed)
        default: 200
      n_candidates:
        type: integer
        minimum: 1
        description: L candidate start sets per run
        default: 10
      n_bootstrap:
        type: integer
        minimum: 10
        description: bootstrap resamples of the N_col interval
        default: 2000
      confidence:
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        description: level of every interval
        default: 0.95
  protocol_study:
    type: [object, "null"]
    additionalProperties: false
    description: >-
      the exact expected-random p_s of every evaluation cell under each protocol reading, beside
      the paper's random rows (no model needed); tables/protocol_study.csv and a figure. A study
      beyond the paper's experiment: null or left out (config.yaml), not run; config/studies.yaml
      turns it on with its keys' defaults below.
    default: null
    required: [n_runs, protocols]
    properties:
      n_runs:
        type: integer
        minimum: 1
        default: 1000
        description: runs per (setting, N, N_fixed) cell and reading (each simulates L candidates)
      protocols:
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [region, jittered, box_jitter]}
        default: [region, jittered, box_jitter]
        description: readings of scenario.protocol to compare
  selectors:
    type: [object, "null"]
    additionalProperties: false
    description: >-
      other ways to choose among a cell's candidates, scored on the stored outcomes of every
      evaluation cell (docs/method.md, "Selectors"); tables/<setting>_selectors.csv. Null (a
      variant config turning it off): not part of `all`.
    properties:
      learned:
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: string}
        default: [paper_mlp, mlp, logistic, gbm, interaction_gbm, set_net]
        description: >-
          learned selectors to score, each a module of safeinit.selection.kinds (the registry
          refuses other names): paper_mlp (the paper's network on the paper-literal map), mlp /
          logistic / gbm (the models of training.models, which must list them), interaction_gbm
          (gradient boosting on the interaction features), set_net (the permutation-invariant
          network trained with a ranking loss on the scene data), nearest (untrained: the
          candidate nearest the proposed starts)
      paper_mlp:
        type: object
        additionalProperties: false
        required: [reference, heading_encoding]
        description: feature map of paper_mlp (its network is training.mlp)
        properties:
          reference:
            enum: [midway, twelve_oclock]
            default: twelve_oclock
            description: counter-clockwise order's reference direction of paper_mlp's features
          heading_encoding:
            enum: [cos_sin, raw]
            default: raw
            description: heading encoding of paper_mlp's features
          augment: &augment
            type: array
            uniqueItems: true
            items: {enum: [rotate, rotate_exact, mirror]}
            default: []
            description: >-
              symmetry augmentation of the training runs (safeinit.datasets.augmentation): rotate (all N
              slot rotations), rotate_exact (those that keep the axis-aligned region box), mirror
              (about the axis through slot 0); the images of the training split are added, the
              validation split stays as drawn; [] off
      interaction:
        type: object
        additionalProperties: false
        required: [meet_radius_factor, meet_window, heading_horizon, value_clip]
        description: the interaction features (safeinit.features.interaction)
        properties:
          meet_radius_factor:
            $ref: "#/$defs/positive"
            default: 1.5
            description: two vehicles meet when their predicted closest approach is below this times R_c
          meet_window:
            $ref: "#/$defs/positive"
            default: 6.0
            description: a meeting on the goal-directed straight paths counts only this early [s]
          heading_horizon:
            $ref: "#/$defs/positive"
            default: 3.0
            description: length of the straight path along the start heading [s]
          value_clip:
            $ref: "#/$defs/positive"
            default: 30.0
            description: pair values above this (and off the grid) are clipped to it [m]
      interaction_gbm:
        type: object
        additionalProperties: false
        required: [max_iter, learning_rate, max_leaf_nodes, l2_regularization]
        description: >-
          histogram gradient boosting (scikit-learn HistGradientBoostingClassifier, no early
          stopping) of the selector interaction_gbm
        properties:
          max_iter:
            type: integer
            minimum: 1
            default: 200
            description: number of boosting iterations (trees) of interaction_gbm
          learning_rate:
            $ref: "#/$defs/positive"
            default: 0.05
            description: shrinkage of interaction_gbm
          max_leaf_nodes:
            type: integer
            minimum: 2
            default: 15
            description: leaves per tree of interaction_gbm
          l2_regularization:
            type: number
            minimum: 0
            default: 0.0
            description: L2 penalty on the leaf values of interaction_gbm
          augment: *augment
      scenes:
        type: object
        additionalProperties: false
        required: [runs, runs_per_shard]
        description: >-
          scene-grouped selector data (rule scene_shard, safeinit.datasets.scene_shards): runs drawn as the
          evaluation draws them (N_fixed uniform on 0..N-1), every one of the evaluation.n_candidates
          candidates simulated; set_net trains on them, every trained selector is judged on the
          held-out share (training.validation_fraction)
        properties:
          runs:
            type: object
            additionalProperties: {type: integer, minimum: 2}
            default: {"4": 2000, "5": 2000, "6": 2000}
            description: scenes per N (each costs evaluation.n_candidates simulations); a key per N of n_vehicles
          runs_per_shard:
            type: integer
            minimum: 1
            default: 1000
            description: scenes per shard file; a scene's content never depends on it
      set_net:
        type: object
        additionalProperties: false
        required: [hidden_units, loss, bce_weight, learning_rate, weight_decay, epochs, batch_scenes]
        description: the set network of the selector set_net (safeinit.models.set_network); threads from training.mlp.torch_threads
        properties:
          hidden_units:
            type: integer
            minimum: 1
            default: 24
            description: width of every hidden layer of set_net (edge, vehicle and readout MLPs)
          edge_units:
            type: [integer, "null"]
            minimum: 1
            default: 16
            description: width of the edge messages (the edge MLP's output); null is hidden_units
          edge_layers:
            enum: [1, 2]
            default: 2
            description: layers of the edge MLP (1 is one ReLU layer on [e_ij, v_i, v_j])
          loss:
            enum: [listwise, pairwise, pointwise]
            default: pointwise
            description: >-
              listwise (softmax over a scene's candidates), pairwise (logistic loss on score
              differences of a scene's successful and failed candidates) or pointwise (binary
              cross-entropy only)
          bce_weight:
            type: number
            minimum: 0
            default: 1.0
            description: weight of the added pointwise binary cross-entropy (> 0 for loss pointwise)
          learning_rate:
            $ref: "#/$defs/positive"
            default: 0.003
            description: Adam step size of set_net
          weight_decay:
            type: number
            minimum: 0
            default: 0.0
            description: Adam weight decay of set_net
          epochs:
            type: integer
            minimum: 1
            default: 15
            description: passes over the training scenes
          batch_scenes:
            type: integer
            minimum: 1
            default: 32
            description: scenes per mini-batch (all candidates of a scene are in one batch)
          training_runs:
            type: boolean
            default: true
            description: >-
              also train the per-N set_net on every run of its N's training shards (data.runs):
              single labelled candidates from the distribution of the region candidates
              (docs/method.md "Scene data and the set network"); needs loss pointwise; false:
              the scenes alone (set_net_any has its own key, any_n.training_runs)
          augment:
            type: array
            uniqueItems: true
            items: {enum: [rotate, rotate_exact, mirror]}
            default: [mirror]
            description: >-
              symmetry augmentation of the per-N set_net's training rows (scenes and runs;
              safeinit.datasets.augmentation): mirror adds the mirror image of every row; the
              held-out scenes stay as drawn; [] off (set_net_any: any_n.augment)
      hybrid_base:
        enum: [paper_mlp, mlp, logistic, gbm, interaction_gbm, set_net]
        default: set_net
        description: learned selector whose top k candidates hybrid_k rolls out (must be in selectors.learned)
      hybrid_k:
        type: array
        uniqueItems: true
        items: {type: integer, minimum: 1}
        default: [2, 3]
        description: k of the hybrid_k selectors (top k of hybrid_base, then rollout of those k)
      timing_runs:
        type: integer
        minimum: 1
        default: 5
        description: runs per cell simulated once more to measure the simulation time per candidate (rollout's online cost)
  mlflow:
    type: object
    additionalProperties: false
    required: [tracking_uri, experiment]
    description: the MLflow tracking and registry store
    properties:
      tracking_uri:
        type: string
        pattern: "^sqlite:///"
        description: local sqlite store, created once by the rule mlflow_store
        default: sqlite:///results/mlflow/mlflow.db
      experiment:
        type: string
        minLength: 1
        description: MLflow experiment of every run
        default: safeinit
  three_vehicle_check:
    description: >-
      The three-vehicle check of the controller (safeinit.studies.three_vehicle): hard three-vehicle runs
      per setting, simulated under every variant; writes tables/three_vehicle_check.csv. A study
      beyond the paper's experiment: null or left out (config.yaml), not run;
      config/studies.yaml turns it on with its keys' defaults below.
    type: [object, "null"]
    default: null
    additionalProperties: false
    required: [runs, start_value_above, confidence, variants]
    properties:
      runs:
        description: hard three-vehicle runs drawn per setting (about a third start at V <= 0, 35-40% are eligible)
        type: integer
        minimum: 1
        default: 32000
      start_value_above:
        description: a run is eligible when every pairwise V at t = 0 is above this (m)
        type: number
        default: 1.5
      confidence:
        description: confidence of the one-sided Clopper-Pearson upper bound on the violation rate
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.95
      variants:
        description: >-
          controller variants by name; each overrides keys of `safety` and optionally
          `simulation.dt` of the configuration ({} is the configured controller)
        type: object
        minProperties: 1
        propertyNames: {pattern: "^[A-Za-z0-9_]+$"}
        default:
          default: {description: "the configured controller"}
          prefer_positive: {description: "prefer avoiders with V > 0 against their partner", safety: {prefer_positive_avoider: true}}
          levels: {description: "safety levels (1.5, 3.0)", safety: {threshold: [1.5, 3.0]}}
          levels_prefer_positive: {description: "safety levels (1.5, 3.0) and prefer_positive_avoider", safety: {threshold: [1.5, 3.0], prefer_positive_avoider: true}}
          dt_005_prefer_positive: {description: "time step 0.05 s and prefer_positive_avoider", safety: {prefer_positive_avoider: true}, simulation: {dt: 0.05}}
        additionalProperties:
          type: object
          additionalProperties: false
          properties:
            description:
              description: what the variant changes (for the reader; not used)
              type: string
            safety:
              description: overrides of `safety.*` (same keys and values as `safety`)
              type: object
              additionalProperties: false
              properties:
                controller: {$ref: "#/properties/safety/properties/controller", description: "overrides safety.controller"}
                threshold: {$ref: "#/properties/safety/properties/threshold", description: "overrides safety.threshold"}
                objective_order: {$ref: "#/properties/safety/properties/objective_order", description: "overrides safety.objective_order"}
                prefer_positive_avoider: {type: boolean, description: "overrides safety.prefer_positive_avoider"}
            simulation:
              description: override of `simulation.dt` (s)
              type: object
              additionalProperties: false
              properties:
                dt: {$ref: "#/$defs/positive", description: "overrides simulation.dt (s)"}
  l_sweep:
    description: >-
      The L sweep (safeinit.studies.candidate_sweep): p_s of random, learned and oracle choice against the number
      of candidates L on every evaluation cell, from one simulation of the largest L per cell;
      writes tables/<setting>_l_sweep.csv and figures/<setting>/l_sweep.png. A study beyond the
      paper's experiment: null or left out (config.yaml), not run; config/studies.yaml turns it
      on with its keys' defaults below.
    type: [object, "null"]
    default: null
    additionalProperties: false
    required: [sizes, n_runs]
    properties:
      sizes:
        description: candidate counts L (the largest is simulated; smaller ones are its prefixes)
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: integer, minimum: 1}
        default: [1, 2, 5, 10, 20, 50]
      n_runs:
        description: runs per (setting, N, N_fixed) cell
        type: integer
        minimum: 1
        default: 200
  robust:
    description: >-
      Selectors under model mismatch and the robust value grid (safeinit.evaluation.robust_cells,
      safeinit.evaluation.robust_tables; config/robust.yaml, docs/method.md "Selectors under
      uncertainty"): the evaluation cells simulated again in every world of `levels`, the learned
      selectors trained on data simulated there, nominal and Monte Carlo rollout, a robust grid
      per setting, the three-vehicle check per level; writes tables/robust_selectors.csv,
      tables/robust_online_timing.csv, tables/robust_grid.csv,
      tables/robust_three_vehicle_check.csv and figures/robust_levels.png. Needs the nominal
      experiment's selectors (`selectors` on) and a nominal world (no `simulation.disturbance`,
      `value_grid.disturbance.turn_rate` 0). Null (the default experiment): not run.
    type: [object, "null"]
    default: null
    additionalProperties: false
    properties:
      levels:
        description: >-
          the disturbance levels (`simulation.disturbance.level`, numbers in docs/method.md
          "Model mismatch"), in the order of the tables and the figure's x axis; `none` is the
          nominal world
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [none, low, medium, high]}
        default: [none, low, medium, high]
      grid_level:
        description: >-
          the robust value grid of every setting is solved for this level's turn-rate bound
          (d_max, on both cars); a level with a turn-rate disturbance. medium's bound does not
          converge on a 101^3 grid within value_grid.time_limit 40 s (docs/method.md section 15)
        enum: [low, medium, high]
        default: low
      mc_draws:
        description: m of mc_rollout_m, fresh disturbance draws per candidate (never the scoring draw)
        type: integer
        minimum: 1
        default: 8
      learned:
        description: >-
          learned selectors trained under every level (and, as <name>_nominal, the nominal
          experiment's), each trained by a rule train_selector_<name> and in selectors.learned
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: string}
        default: [paper_mlp, interaction_gbm, set_net]
      hybrid_base:
        description: hybrid_k takes the top k of this selector (trained under the level), rolled out nominally; one of learned
        type: string
        default: set_net
      hybrid_k:
        description: candidates rolled out by hybrid_k
        type: array
        uniqueItems: true
        items: {type: integer, minimum: 1}
        default: [2, 3]
      timing_runs:
        description: runs per cell simulated once more to time the rollouts
        type: integer
        minimum: 1
        default: 5
      three_vehicle_runs:
        description: >-
          hard three-vehicle runs per setting of the check per level and grid (the configured
          controller; eligible by the values of the grid flown)
        type: integer
        minimum: 1
        default: 32000
  any_n:
    description: >-
      One selector for any team size (safeinit.evaluation.any_n; docs/method.md "One selector for
      any N"): set_net_any, one set network per setting with scale-free features, trained on the
      scene data of every N of `train_n` and scored on the evaluation cells of every N of
      n_vehicles beside the per-N selectors of `compare`, and on zero-shot cells of `zero_shot_n`
      (simulated, never trained on); writes tables/<setting>_any_n.csv,
      tables/<setting>_any_n_online_timing.csv and figures/any_n_closure.png. The network and its
      features are shaped by selectors.set_net and selectors.interaction (their schema defaults
      when `selectors` is null). Null (a variant config turning it off): not part of `all`.
    type: [object, "null"]
    additionalProperties: false
    properties:
      train_n:
        description: >-
          the N whose scene data train set_net_any (selectors.scenes.runs scenes of an N it lists,
          `scenes` scenes of any other N, drawn for training only)
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: integer, minimum: 2}
        default: [4, 5, 6]
      scenes:
        description: scenes of each N of train_n that selectors.scenes.runs does not list
        type: integer
        minimum: 1
        default: 2000
      zero_shot_n:
        description: >-
          N of the zero-shot cells (every N_fixed, evaluation.n_runs runs of evaluation.n_candidates
          candidates, drawn as evaluation cells of that N would be); none may be in train_n
        type: array
        uniqueItems: true
        items: {type: integer, minimum: 2}
        default: []
      compare:
        description: >-
          per-N selectors scored beside set_net_any on the evaluation cells: of selectors.learned,
          or models of training.models (mlp is the paper's network of the evaluation cells)
        type: array
        uniqueItems: true
        items: {type: string}
        default: [set_net, paper_mlp, interaction_gbm]
      training_runs:
        description: >-
          also train on every run of the training shards (data.runs) of each N of train_n that
          n_vehicles holds: single labelled candidates from the distribution of the region
          candidates (docs/method.md "One selector for any N"); needs selectors.set_net.loss
          pointwise; false: the scenes alone
        type: boolean
        default: true
      augment:
        description: >-
          symmetry augmentation of set_net_any's training rows (scenes and runs;
          safeinit.datasets.augmentation): mirror adds the mirror image of every row (the set
          features are rotation invariant, so rotate and rotate_exact only repeat rows); the
          held-out scenes stay as drawn; [] off
        type: array
        uniqueItems: true
        items: {enum: [rotate, rotate_exact, mirror]}
        default: [mirror]
      epochs:
        description: >-
          passes over the pooled training rows (every other hyper-parameter is selectors.set_net's)
        type: integer
        minimum: 1
        default: 16
  learning_curve:
    description: >-
      Learning curves (safeinit.studies.learning_curve, config/learning_curve.yaml; target rule
      learning_curve: tables/<setting>_learning_curve.csv, figures/<setting>/learning_curve.png).
      Null (the default experiment): not run. Further checks: safeinit.studies.learning_curve.curve_settings
    type: [object, "null"]
    default: null
    additionalProperties: false
    properties:
      selectors:
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: string}
        default: [paper_mlp, mlp, interaction_gbm]
        description: >-
          selectors to train at each size: trained by train_selector or models of
          training.models, built by the selector registry; set_net trains on scene data,
          multiples of selectors.scenes.runs[N] scenes, the default's held-out scenes kept out;
          every point is also judged on those held-out scenes
      multiples:
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: integer, minimum: 1}
        default: [1, 3, 10, 30]
        description: training-set sizes as multiples of data.runs[N], nested prefixes of one data set
      n_vehicles:
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: integer, minimum: 2}
        default: [5]
        description: the N of the curves, each in n_vehicles
      max_multiple:
        type: object
        additionalProperties: {type: integer, minimum: 1}
        default: {}
        description: per selector the largest multiple trained (a budget cap)
      cells:
        type: [string, "null"]
        default: null
        description: >-
          null: this run's own evaluation cells; else a folder holding
          evaluation/<setting>/N<n>/fixed<f>.npz, relative to the working directory, valid while
          the scenario, candidates, simulation, safety and evaluation keys equal that run's
