# Figures for `snakemake --report` (filled in by the figures rules below).


def figure_targets():
    return []
