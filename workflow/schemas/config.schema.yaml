$schema: "https://json-schema.org/draft/2020-12/schema"
description: safeinit pipeline configuration (see README, "Configuration")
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
  output_dir: {type: string, minLength: 1}
  seed: {type: integer, minimum: 0}
  settings:
    type: object
    minProperties: 1
    propertyNames: {pattern: "^[A-Za-z0-9_]+$"}
    additionalProperties:
      type: object
      additionalProperties: false
      required: [speed, danger_radius]
      properties:
        speed: {$ref: "#/$defs/positive"}
        danger_radius: {$ref: "#/$defs/positive"}
  n_vehicles:
    type: array
    minItems: 1
    uniqueItems: true
    items: {type: integer, minimum: 2, maximum: 12}
  vehicle:
    type: object
    additionalProperties: false
    required: [max_turn_rate, goal_radius, heading_gain]
    properties:
      max_turn_rate: {$ref: "#/$defs/positive"}
      goal_radius: {$ref: "#/$defs/positive"}
      heading_gain: {$ref: "#/$defs/positive"}
  simulation:
    type: object
    additionalProperties: false
    required: [dt, t_max, threads]
    properties:
      dt: {$ref: "#/$defs/positive"}
      t_max: {$ref: "#/$defs/positive"}
      threads: {type: integer, minimum: 1}
  value_grid:
    type: object
    additionalProperties: false
    required: [x_range, y_range, n_points, spatial_scheme, time_scheme, cfl, tolerance,
               residual_window, time_limit, threads]
    properties:
      x_range: {$ref: "#/$defs/range"}
      y_range: {$ref: "#/$defs/range"}
      n_points:
        type: array
        minItems: 3
        maxItems: 3
        items: {type: integer, minimum: 3}
      spatial_scheme: {enum: [eno2, weno5]}
      time_scheme: {enum: [tvd_rk2, tvd_rk3]}
      cfl: {type: number, exclusiveMinimum: 0, maximum: 1}
      tolerance: {$ref: "#/$defs/positive"}
      residual_window: {$ref: "#/$defs/positive"}
      time_limit: {$ref: "#/$defs/positive"}
      threads: {type: integer, minimum: 1}
  safety:
    type: object
    additionalProperties: false
    required: [controller, threshold, objective_order, prefer_positive_avoider]
    properties:
      controller: {enum: [assignment, lowest_value, goal_only]}
      threshold:
        oneOf:
          - {$ref: "#/$defs/positive"}
          - type: array
            minItems: 1
            uniqueItems: true
            items: {$ref: "#/$defs/positive"}
      objective_order: {enum: [keep_first, value_first]}
      prefer_positive_avoider: {type: boolean}
  scenario:
    type: object
    additionalProperties: false
    required: [base_radius, radius_per_vehicle, origin_jitter_xy, origin_jitter_heading]
    properties:
      base_radius: {$ref: "#/$defs/positive"}
      radius_per_vehicle: {$ref: "#/$defs/nonneg"}
      origin_jitter_xy: {$ref: "#/$defs/nonneg"}
      origin_jitter_heading: {type: number, minimum: 0, maximum: 3.141592653589793}
  candidates:
    type: object
    additionalProperties: false
    required: [box_xy, box_heading]
    properties:
      box_xy: {$ref: "#/$defs/nonneg"}
      box_heading: {type: number, minimum: 0, maximum: 3.141592653589793}
  data:
    type: object
    additionalProperties: false
    required: [runs, runs_per_shard]
    properties:
      runs: {$ref: "#/$defs/per_n_int"}
      runs_per_shard: {type: integer, minimum: 1}
  features:
    type: object
    additionalProperties: false
    required: [heading_encoding]
    properties:
      heading_encoding: {enum: [raw, cos_sin]}
  training:
    type: object
    additionalProperties: false
    required: [models, validation_fraction, mlp, logistic, gbm]
    properties:
      models:
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [mlp, logistic, gbm]}
      validation_fraction: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
      mlp:
        type: object
        additionalProperties: false
        required: [hidden_units, learning_rate, epochs, batch_size, torch_threads]
        properties:
          hidden_units: {$ref: "#/$defs/per_n_int"}
          learning_rate: {$ref: "#/$defs/positive"}
          epochs: {type: integer, minimum: 1}
          batch_size: {type: integer, minimum: 1}
          torch_threads: {type: integer, minimum: 1}
      logistic:
        type: object
        additionalProperties: false
        required: [C]
        properties:
          C: {$ref: "#/$defs/positive"}
      gbm:
        type: object
        additionalProperties: false
        required: [n_estimators, max_depth, learning_rate]
        properties:
          n_estimators: {type: integer, minimum: 1}
          max_depth: {type: integer, minimum: 1}
          learning_rate: {$ref: "#/$defs/positive"}
  evaluation:
    type: object
    additionalProperties: false
    required: [model, n_runs, n_candidates, n_bootstrap, confidence]
    properties:
      model: {enum: [mlp, logistic, gbm]}
      n_runs: {type: integer, minimum: 1}
      n_candidates: {type: integer, minimum: 1}
      n_bootstrap: {type: integer, minimum: 10}
      confidence: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
  mlflow:
    type: object
    additionalProperties: false
    required: [tracking_uri, experiment]
    properties:
      tracking_uri: {type: string, pattern: "^sqlite:///"}
      experiment: {type: string, minLength: 1}
  three_vehicle_check:
    description: >-
      The three-vehicle check of the controller (safeinit.three_vehicle): hard three-vehicle runs
      per setting, simulated under every variant; writes tables/three_vehicle_check.csv. Left out
      or null (a variant config turning it off), the check is not run.
    type: [object, "null"]
    additionalProperties: false
    required: [runs, start_value_above, confidence, variants]
    default:
      runs: 32000
      start_value_above: 1.5
      confidence: 0.95
      variants: {default: {description: "the configured safety controller"}}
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
        default: {default: {description: "the configured safety controller"}}
        additionalProperties:
          type: object
          additionalProperties: false
          properties:
            description:
              description: what the variant changes (for the reader; not used)
              type: string
              default: ""
            safety:
              description: overrides of `safety.*` (same keys and values as `safety`)
              type: object
              additionalProperties: false
              default: {}
              properties:
                controller: {$ref: "#/properties/safety/properties/controller"}
                threshold: {$ref: "#/properties/safety/properties/threshold"}
                objective_order: {$ref: "#/properties/safety/properties/objective_order"}
                prefer_positive_avoider: {type: boolean}
            simulation:
              description: override of `simulation.dt` (s)
              type: object
              additionalProperties: false
              default: {}
              properties:
                dt: {$ref: "#/$defs/positive"}
  l_sweep:
    description: >-
      The L sweep (safeinit.l_sweep): p_s of random, learned and oracle choice against the number
      of candidates L on every evaluation cell, from one simulation of the largest L per cell;
      writes tables/<setting>_l_sweep.csv and figures/<setting>/l_sweep.png. Left out or null
      (a variant config turning it off), not run.
    type: [object, "null"]
    additionalProperties: false
    required: [sizes, n_runs]
    default: {sizes: [1, 2, 5, 10, 20, 50], n_runs: 200}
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
