"""The paper-layout table of one setting as a small HTML page for `snakemake --report`.

Each entry is ours beside the paper's (``ours / paper``) where the paper has that cell (its
Tables I and II: N = 4, 5, 6), ours alone elsewhere; ``-`` where N_fixed >= N. The page is built
from the ``*_paper_layout.csv`` table as written (its strings, nothing recomputed), so the report
shows exactly the committed numbers.
"""

import html
import re

import pandas as pd

from safeinit.core.io import write_text_atomic
from safeinit.evaluation.paper_tables import load_paper_tables

# N_col_per_run (violations per run) is compared with the paper's printed N_col, which is that unit
COLUMN = re.compile(r"^N_fixed=(\d+) (p_s|N_col_per_run|N_col)$")
PAPER_METRIC = {"p_s": "p_s", "N_col_per_run": "N_col", "N_col": "N_col"}
STRATEGY = {"Learned": "learned", "Random": "random"}


def paper_value(paper_df, setting, n, n_fixed, strategy, metric):
    """The paper's entry (as printed, ``%g``) or ``None`` where the paper has no such cell."""
    hit = paper_df[(paper_df["setting"] == setting) & (paper_df["n_vehicles"] == n)
                   & (paper_df["n_fixed"] == n_fixed) & (paper_df["strategy"] == strategy)]
    return None if hit.empty else f"{float(hit.iloc[0][metric]):g}"


def side_by_side(layout, paper_df, setting):
    """``layout`` (strings, a paper-layout table) with every ``N_fixed=f`` entry written
    ``ours / paper`` where the paper has it; other columns unchanged."""
    out = layout.astype(str).copy()
    for col in layout.columns:
        match = COLUMN.match(col)
        if not match:
            continue
        n_fixed, metric = int(match.group(1)), PAPER_METRIC[match.group(2)]
        for i, row in layout.iterrows():
            ours = str(row[col])
            strategy = STRATEGY.get(str(row["strategy"]))
            paper = (paper_value(paper_df, setting, int(row["N"]), n_fixed, strategy, metric)
                     if strategy and ours != "-" else None)
            out.at[i, col] = ours if paper is None else f"{ours} / {paper}"
    return out


PAGE_STYLE = """
body { font-family: sans-serif; font-size: 13px; }
.scroll { overflow-x: auto; max-width: 100%; }
table { border-collapse: collapse; }
th, td { border: 1px solid #bbb; padding: 3px 6px; text-align: right; white-space: nowrap; }
th { background: #eee; position: sticky; top: 0; }
"""


def table_html(table, title, note, path):
    """Write ``table`` (a DataFrame, its cells written as they are) as a standalone HTML page:
    ``title``, a paragraph ``note`` (HTML) and the table in a box that scrolls sideways, so a
    table wider than the report's frame is never cut off."""
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in table.columns)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(v))}</td>" for v in row) + "</tr>"
                   for row in table.itertuples(index=False))
    page = f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>{PAGE_STYLE}</style></head><body>
<h3>{html.escape(title)}</h3>
<p>{note}</p>
<div class="scroll"><table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>
</body></html>
"""
    write_text_atomic(path, page)


PAPER_LAYOUT_NOTE = """Each entry: ours / the paper's (where the paper has the cell). p_s in %;
N_col_per_run = violations per run (the mean over the N_runs runs of a cell of the violations
counted in a run), the unit of the paper's printed N_col; - where N_fixed &ge; N."""

#: the tables of the report besides the paper's layout: title and note (HTML) of each page
TABLE_PAGES = {
    "cells": ("{setting}: every cell (N, N_fixed), all strategies",
              "The rows of <code>tables/{setting}_cells.csv</code> as written: p_s (%) with its "
              "interval (<code>_low</code>, <code>_high</code>), violations per run, N_col = "
              "violations / (N x N_runs), timeouts, the learned - random differences with their "
              "paired intervals and tests, and the share of the gap closed."),
    "selectors": ("{setting}: every selector per cell and pooled",
                  "The rows of <code>tables/{setting}_selectors.csv</code> as written: per "
                  "selector and cell (and pooled over the cells: <code>all</code>), p_s (%) with "
                  "its interval, violations per run, the expected-random and oracle p_s, the share "
                  "of the gap between them closed (0 random, 1 oracle) and McNemar's test against "
                  "the reference selector."),
}


def paper_layout_html(layout, paper_df, setting, title, path):
    """Write the side-by-side table (:func:`side_by_side`) as a standalone HTML page."""
    table_html(side_by_side(layout, paper_df, setting), title, PAPER_LAYOUT_NOTE, path)


def report_table_page(name, table, setting, path):
    """Write the report page of table ``name`` (a key of :data:`TABLE_PAGES`) of ``setting``."""
    if name not in TABLE_PAGES:
        raise ValueError(f"no report page for table {name!r}: one of {sorted(TABLE_PAGES)}")
    title, note = TABLE_PAGES[name]
    table_html(table, title.format(setting=setting), note.format(setting=setting), path)


def read_layout(path):
    """A paper-layout CSV as strings (``-`` and numbers exactly as written)."""
    return pd.read_csv(path, dtype=str, keep_default_na=False)


def paper_layout_markdown(layout, paper_df, setting):
    """The side-by-side table (:func:`side_by_side`) as a Markdown table, for the README."""
    table = side_by_side(layout, paper_df, setting)
    lines = ["| " + " | ".join(table.columns) + " |", "|" + "---|" * len(table.columns)]
    lines += ["| " + " | ".join(row) + " |" for row in table.itertuples(index=False)]
    return "\n".join(lines) + "\n"


def main(argv=None):
    """``python -m safeinit.report.tables TABLES_DIR SETTING...``: print each setting's
    paper-layout table beside the paper's as Markdown (the README's result tables)."""
    import argparse
    from pathlib import Path


    parser = argparse.ArgumentParser(prog="safeinit tables", description=main.__doc__,
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("tables_dir", help="the folder of <setting>_paper_layout.csv")
    parser.add_argument("settings", nargs="+", help="the settings to print, e.g. v6_r4 v5_r5")
    args = parser.parse_args(argv)
    paper = load_paper_tables()
    for setting in args.settings:
        layout = read_layout(Path(args.tables_dir) / f"{setting}_paper_layout.csv")
        print(paper_layout_markdown(layout, paper, setting))


if __name__ == "__main__":
    main()
