"""Reproduction check: compare the tables of a run with committed expected tables.

``python -m safeinit.pipeline.reproduce RESULT_DIR EXPECTED_DIR`` compares every ``*.csv`` of
``EXPECTED_DIR`` (timing tables excepted: wall times vary) with the file of the same name in
``RESULT_DIR`` cell by cell, prints each differing cell, and exits non-zero on any difference.
The tables are written pre-rounded, so the comparison is exact on their text.
"""

import argparse
import sys
from pathlib import Path

import pandas as pd

SKIPPED_SUFFIX = "_online_timing.csv"


def compare_tables(result_dir, expected_dir):
    """List of human-readable differences between the two folders' tables (empty if equal)."""
    result_dir, expected_dir = Path(result_dir), Path(expected_dir)
    expected_files = sorted(p for p in expected_dir.glob("*.csv") if not p.name.endswith(SKIPPED_SUFFIX))
    if not expected_files:
        return [f"{expected_dir}: no expected tables found"]
    problems = []
    for expected in expected_files:
        result = result_dir / expected.name
        if not result.exists():
            problems.append(f"{result}: missing (expected like {expected})")
            continue
        want = pd.read_csv(expected, dtype=str, keep_default_na=False)
        have = pd.read_csv(result, dtype=str, keep_default_na=False)
        if list(want.columns) != list(have.columns) or want.shape != have.shape:
            problems.append(f"{result}: shape/columns {have.shape} {list(have.columns)[:6]}... differ "
                            f"from {want.shape} {list(want.columns)[:6]}...")
            continue
        for row, col in zip(*((want != have).to_numpy().nonzero())):
            problems.append(f"{expected.name} row {row} column {want.columns[col]!r}: "
                            f"expected {want.iat[row, col]!r}, got {have.iat[row, col]!r}")
    return problems


def main(argv=None):
    parser = argparse.ArgumentParser(prog="safeinit reproduce", description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("result_dir", help="the tables of the run, e.g. results/ci/tables")
    parser.add_argument("expected_dir", help="the expected tables, e.g. tests/expected/ci_tables")
    args = parser.parse_args(argv)
    problems = compare_tables(args.result_dir, args.expected_dir)
    if problems:
        print(f"reproduction check FAILED: {len(problems)} differences", file=sys.stderr)
        for line in problems[:200]:
            print("  " + line, file=sys.stderr)
        return 1
    print(f"reproduction check passed: tables in {args.result_dir} equal {args.expected_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
