"""Where a pipeline run's time goes: job-seconds per rule, job counts and the start-up share.

Reads what a finished run left under its ``output_dir``:

* ``benchmarks/**.tsv`` -- Snakemake's per-job benchmark file (the ``benchmark:`` directive of
  every rule): ``s`` is the wall time of the job's process (s);
* ``logs/**.log`` -- each job's log, whose last line (``workflow/scripts/_common.py``) reads
  ``timing: start-up A s, body B s, manifest M s``: ``A`` from the process's start to the rule's
  body (the interpreter, the imports, Snakemake's script preamble), ``B`` the body itself (reading
  inputs, the science, writing outputs), ``M`` the job's record in the output folder's manifest
  (a SHA-256 of each output; counted in ``after s`` below).

The start-up share of a rule is ``sum(A) / sum(s)``: the part of its job-seconds spent before any
work; ``after s`` is what is left, ``sum(s - A - B)``: the process's exit (interpreter shutdown,
``atexit`` handlers, threads joined) and the benchmark's sampling slack.  With ``--snakemake-log`` (``.snakemake/log/<date>.snakemake.log`` of the run) the run's
wall time from its first to its last timestamp is printed too; with ``--compile-marker`` (the
``compiled.json`` that ``safeinit.pipeline.compile_kernels`` wrote into the numba cache folder before the
jobs started) the seconds of that compile. The first line names the machine (CPU model, cores,
library versions).

    python tools/pipeline.py results/ci [--snakemake-log .snakemake/log/....snakemake.log]
        [--compile-marker src/safeinit/__pycache__/numba-<key>/compiled.json]
"""

import argparse
import csv
import re
import sys
from collections import defaultdict
from datetime import datetime
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from _machine import machine_line  # noqa: E402  (benchmarks/_machine.py)

TIMING = re.compile(r"timing: start-up ([0-9.]+) s, body ([0-9.]+) s")
# (rule, job) of a benchmark file (``b:``) or job log (``l:``) from its path under benchmarks/ or
# logs/ without suffix: the first pattern that matches; the job is what the two paths share.
JOBS = [
    (r"[bl]:data/(?P<job>.+)", "data_shard"),
    (r"[bl]:value_grid/(?P<job>.+)", "value_grid"),
    (r"[bl]:evaluate/(?P<job>.+/fixed\d+)", "evaluate_cell"),
    (r"[bl]:evaluate/(?P<job>.+/N\d+)", "evaluate_cells"),  # evaluate_cells_N<n>, all N
    (r"[bl]:tables/(?P<job>.+)", "tables"),
    (r"[bl]:train/(?P<job>.+/(?P<kind>mlp|logistic|gbm))", "train_{kind}"),
    (r"l:figures/protocol_study", "fig_protocol_study"),
    (r"b:fig_protocol_study", "fig_protocol_study"),
    (r"[bl]:figures/(?P<job>[^/]+/N\d+)", "figures_n"),
    (r"[bl]:figures/(?P<job>.+/(?P<name>[a-z_]+))", "fig_{name}"),
    (r"[bl]:protocol_study/tables", "protocol_study"),
    (r"[bl]:protocol_study/(?P<job>.+)", "protocol_study_part"),
    (r"l:l_sweep/(?P<job>[^/]+)/table", "l_sweep_table"),
    (r"b:l_sweep_table/(?P<job>.+)", "l_sweep_table"),
    (r"[bl]:l_sweep/(?P<job>.+)", "l_sweep_cells"),
    (r"l:report/(?P<job>.+)_paper_layout", "report_table"),
    (r"b:report_table/(?P<job>.+)", "report_table"),
    (r"l:report/(?P<job>.+)_(?P<table>cells|selectors)", "report_table_{table}"),
    (r"b:report_table_(?P<table>cells|selectors)/(?P<job>.+)", "report_table_{table}"),
    (r"[bl]:(?P<rule>[a-z_]+)/(?P<job>.+)", "{rule}"),
    (r"[bl]:(?P<rule>[a-z_]+)", "{rule}"),
]


def job_of(relative, kind):
    """``(rule, job)`` of a file ``relative`` to benchmarks/ (``kind="b"``) or logs/ (``"l"``)."""
    key = f"{kind}:{relative.with_suffix('').as_posix()}"
    for pattern, rule in JOBS:
        match = re.fullmatch(pattern, key)
        if match:
            groups = match.groupdict()
            return rule.format(**groups), groups.get("job") or ""
    return key, ""


def rule_of(relative):
    """The rule a benchmark file belongs to, from its path under benchmarks/."""
    return job_of(relative, "b")[0]


def read_benchmarks(out):
    """``{(rule, job path): wall seconds}`` of every benchmark file under ``out/benchmarks``."""
    walls = {}
    root = out / "benchmarks"
    for path in sorted(root.rglob("*.tsv")):
        with path.open() as handle:
            rows = list(csv.DictReader(handle, delimiter="\t"))
        if rows:
            walls[job_of(path.relative_to(root), "b")] = \
                sum(float(r["s"]) for r in rows) / len(rows)
    return walls


def read_log_timings(out):
    """``{(rule, job path): (start-up s, body s)}`` from the last timing line of every job log."""
    timings = {}
    root = out / "logs"
    for path in sorted(root.rglob("*.log")):
        found = TIMING.findall(path.read_text(errors="replace"))
        if found:
            timings[job_of(path.relative_to(root), "l")] = tuple(map(float, found[-1]))
    return timings


def snakemake_wall_time(log_path):
    """Seconds between the first and the last ``[Sun Dec 13 03:40:01 2026]`` stamp of the log."""
    stamps = re.findall(r"^\[(\w{3} \w{3} +\d+ \d\d:\d\d:\d\d \d{4})\]$", Path(log_path).read_text(),
                        flags=re.MULTILINE)
    if len(stamps) < 2:
        return None
    parse = [datetime.strptime(" ".join(s.split()), "%a %b %d %H:%M:%S %Y") for s in stamps]
    return (parse[-1] - parse[0]).total_seconds()


def summarise(out):
    """Rows ``(rule, jobs, job-seconds, mean s/job, start-up s, body s, start-up share)``."""
    walls, timings = read_benchmarks(out), read_log_timings(out)
    per_rule = defaultdict(lambda: [0, 0.0, 0.0, 0.0, 0])
    for key, wall in walls.items():
        row = per_rule[key[0]]
        row[0] += 1
        row[1] += wall
        if key in timings:
            row[2] += timings[key][0]
            row[3] += timings[key][1]
            row[4] += 1
    rows = []
    for rule, (jobs, seconds, startup, body, timed) in sorted(per_rule.items(), key=lambda kv: -kv[1][1]):
        share = startup / seconds if timed == jobs and seconds > 0 else float("nan")
        rows.append((rule, jobs, seconds, seconds / jobs, startup, body, share))
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("output_dir", type=Path, help="the run's output_dir (e.g. results/ci)")
    parser.add_argument("--snakemake-log", type=Path, help="the run's .snakemake/log/*.snakemake.log")
    parser.add_argument("--compile-marker", type=Path,
                        help="compiled.json of the kernel compile before the run's jobs")
    args = parser.parse_args(argv)
    print(machine_line())
    rows = summarise(args.output_dir)
    if not rows:
        print(f"no benchmark files under {args.output_dir / 'benchmarks'}", file=sys.stderr)
        return 1
    print(f"{'rule':<21} {'jobs':>5} {'job-s':>9} {'s/job':>7} {'start-up s':>11} {'body s':>9} "
          f"{'after s':>8} {'start-up share':>15}")
    total = [0, 0.0, 0.0, 0.0]
    for rule, jobs, seconds, mean, startup, body, share in rows:
        print(f"{rule:<21} {jobs:>5d} {seconds:>9.1f} {mean:>7.2f} {startup:>11.1f} {body:>9.1f} "
              f"{seconds - startup - body:>8.1f} {share:>15.0%}")
        total = [total[0] + jobs, total[1] + seconds, total[2] + startup, total[3] + body]
    print(f"{'all':<21} {total[0]:>5d} {total[1]:>9.1f} {total[1] / total[0]:>7.2f} {total[2]:>11.1f} "
          f"{total[3]:>9.1f} {total[1] - total[2] - total[3]:>8.1f} {total[2] / total[1]:>15.0%}")
    if args.snakemake_log:
        wall = snakemake_wall_time(args.snakemake_log)
        if wall is not None:
            print(f"wall time of the run: {wall:.0f} s ({total[1] / wall:.2f} jobs running on average)")
    if args.compile_marker:
        import json

        record = json.loads(args.compile_marker.read_text())
        groups = record.get("seconds", {})
        cpu = sum(sum(parts.values()) for parts in groups.values())
        print(f"kernel compile before the jobs: {record.get('wall_seconds', float('nan')):.1f} s "
              f"wall, {cpu:.1f} s in its {len(groups)} processes' kernels")
    return 0


if __name__ == "__main__":
    sys.exit(main())
