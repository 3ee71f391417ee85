# safeinit: learning safe initial states for multi-vehicle systems.
# Rules live in workflow/rules/*.smk, one file per topic; the science lives in src/safeinit.
# The configuration: config.yaml, or a --configfile that changes the keys it gives over the file
# its `base:` names (config.yaml when none), then any --config key=value. No `configfile:`
# directive on purpose: workflow/rules/common.smk, safeinit.pipeline.config.run_config.


include: "workflow/rules/common.smk"
include: "workflow/rules/value_grid.smk"
include: "workflow/rules/data.smk"
include: "workflow/rules/training.smk"
include: "workflow/rules/evaluation.smk"
include: "workflow/rules/figures.smk"


if PROTOCOL_STUDY_ON:  # a study beyond the paper's experiment: config/studies.yaml turns it on
    include: "workflow/rules/protocol_study.smk"


include: "workflow/rules/checks.smk"
include: "workflow/rules/tracking.smk"
include: "workflow/rules/selectors.smk"
include: "workflow/rules/learning_curve.smk"


if ROBUST_ON:  # selectors under model mismatch: config/robust.yaml turns it on
    include: "workflow/rules/robust.smk"


if ANY_N_ON:  # one set network for any team size (section any_n)
    include: "workflow/rules/any_n.smk"


rule all:
    input:
        all_targets(),
        check_targets(),
    default_target: True
