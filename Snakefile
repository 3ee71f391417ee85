# safeinit: learning safe initial states for multi-vehicle systems.
# Rules live in workflow/rules/*.smk, one file per topic; the science lives in src/safeinit.
configfile: "config.yaml"


include: "workflow/rules/common.smk"
include: "workflow/rules/value_grid.smk"
include: "workflow/rules/data.smk"
include: "workflow/rules/training.smk"
include: "workflow/rules/evaluation.smk"
include: "workflow/rules/figures.smk"
include: "workflow/rules/tracking.smk"


rule all:
    input:
        all_targets(),
    default_target: True
