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
  protocol_study:
    type: object
    additionalProperties: false
    description: >-
      the exact expected-random p_s of every evaluation cell under each protocol reading, beside
      the paper's random rows (no model needed); tables/protocol_study.csv and a figure
    default: {n_runs: 1000, protocols: [region, jittered, box_jitter]}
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
  mlflow:
    type: object
    additionalProperties: false
    required: [tracking_uri, experiment]
    properties:
      tracking_uri: {type: string, pattern: "^sqlite:///"}
      experiment: {type: string, minLength: 1}
