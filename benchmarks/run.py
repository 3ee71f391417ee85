"""Run the speed benchmarks (``benchmarks/bench_*.py``), print a table and record them as JSON.

    python benchmarks/run.py [NAME ...] [--quick] [--repeat K] [--out FILE]
                             [--set NAME.KEY=VALUE ...] [--results DIR]
    python benchmarks/run.py --list
    python benchmarks/run.py --markdown FILE.json

Every case is timed the same way: its inputs are built (untimed), one warm-up call (numba
compilation, torch's first call), then ``--repeat`` timed calls; the record keeps every call's
wall seconds, the fastest and the median, the fastest call's CPU seconds of this process, and
the throughput (units of work per second of the fastest call). On a shared machine the fastest
call is what the code costs, the median what it got.

The JSON (written to a temporary file and renamed, so no half file is left) goes to
``benchmarks/results/<UTC date>-<cpu>.json`` unless ``--out`` names another; ``--markdown``
renders a recording as the Markdown tables of ``docs/benchmarks.md``.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

import yaml

BENCHMARKS = Path(__file__).resolve().parent
REPO = BENCHMARKS.parent
# the tree's own package first (an installed safeinit may be another checkout's), and the
# helpers beside this file (_common, _machine)
sys.path[:0] = [str(REPO / "src"), str(BENCHMARKS)]

from _common import ALREADY_WARM, MissingInput  # noqa: E402
from _machine import machine_record  # noqa: E402

SCHEMA = "safeinit-benchmarks/1"
DEFAULT_REPEAT = 5
QUICK_REPEAT = 3
#: libraries whose versions the record keeps (beside Python's)
VERSIONED = ("numpy", "numba", "torch", "scikit-learn")


# ---------------------------------------------------------------------------------------------
# the benchmark modules
# ---------------------------------------------------------------------------------------------
def benchmark_modules() -> dict:
    """``{name: module}`` of every ``benchmarks/bench_<name>.py``, by name."""
    modules = {}
    for path in sorted(BENCHMARKS.glob("bench_*.py")):
        name = path.stem.removeprefix("bench_")
        spec = importlib.util.spec_from_file_location(f"bench_{name}", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        modules[name] = module
    return modules


def summary_line(module) -> str:
    return (module.__doc__ or "").strip().splitlines()[0]


def parse_value(text: str, default):
    """A ``--set`` value in the type of its default: YAML scalars, and comma-separated lists
    where the default is a list (``sizes=3,6``)."""
    if isinstance(default, list) and not text.lstrip().startswith("["):
        return [yaml.safe_load(item) for item in text.split(",") if item.strip()]
    return yaml.safe_load(text)


def benchmark_parameters(modules, names, quick, assignments, results):
    """``{name: parameters}``: each module's defaults, then its ``QUICK`` overrides with
    ``--quick``, ``--results`` and the ``--set NAME.KEY=VALUE`` assignments."""
    params = {}
    for name in names:
        module = modules[name]
        params[name] = dict(module.PARAMETERS)
        if quick:
            params[name].update(getattr(module, "QUICK", {}))
        if results is not None and "results" in params[name]:
            params[name]["results"] = str(results)
    for assignment in assignments:
        target, sep, text = assignment.partition("=")
        name, dot, key = target.partition(".")
        if not sep or not dot:
            raise ValueError(f"--set {assignment!r}: expected NAME.KEY=VALUE")
        if name not in modules:
            raise ValueError(f"--set {assignment!r}: no benchmark {name!r} ({', '.join(modules)})")
        if key not in modules[name].PARAMETERS:
            raise ValueError(f"--set {assignment!r}: benchmark {name!r} has no parameter "
                             f"{key!r} ({', '.join(modules[name].PARAMETERS)})")
        if name in params:
            params[name][key] = parse_value(text, modules[name].PARAMETERS[key])
    return params


# ---------------------------------------------------------------------------------------------
# the timing loop
# ---------------------------------------------------------------------------------------------
def time_case(case, repeat: int) -> dict:
    """The record of one case: prepare it, warm up once, then ``repeat`` timed calls (fewer when
    the case caps them); seconds are wall seconds (``time.perf_counter``), CPU seconds this
    process's (``time.process_time``, all its threads)."""
    record = {"case": case.name, "unit": case.unit, "config": case.config}
    try:
        workload = case.prepare()
    except MissingInput as missing:
        return {**record, "skipped": str(missing)}
    if case.unit not in workload.units:
        raise ValueError(f"case {case.name}: unit {case.unit!r} not among {list(workload.units)}")
    if workload.warm_up is not ALREADY_WARM:
        (workload.warm_up or workload.call)()
    wall, cpu = [], []
    for _ in range(min(repeat, case.max_repeat or repeat)):
        cpu_started, started = time.process_time(), time.perf_counter()
        result = workload.call()
        wall.append(time.perf_counter() - started)
        cpu.append(time.process_time() - cpu_started)
    fastest = min(wall)
    return {**record, "units_per_call": workload.units, "repeats": len(wall),
            "seconds": wall, "min_s": fastest, "median_s": statistics.median(wall),
            "cpu_s_of_fastest": cpu[wall.index(fastest)],
            "per_second": {unit: count / fastest for unit, count in workload.units.items()},
            "seconds_per_unit": {unit: fastest / count
                                 for unit, count in workload.units.items() if count},
            "figures": workload.figures(result) if workload.figures else {}}


def add_shares(records: list[dict], cases) -> None:
    """``share_of``: a case's fastest time as a share of another case's of the benchmark."""
    by_name = {r["case"]: r for r in records}
    for case in cases:
        mine, theirs = by_name.get(case.name), by_name.get(case.share_of)
        if case.share_of and mine and theirs and "min_s" in mine and "min_s" in theirs:
            mine["share_of"] = {"case": case.share_of, "share": mine["min_s"] / theirs["min_s"]}


# ---------------------------------------------------------------------------------------------
# the record
# ---------------------------------------------------------------------------------------------
def library_versions() -> dict:
    versions = {"python": platform.python_version()}
    for package in VERSIONED:
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = None
    return versions


def git_commit() -> dict:
    """The commit of the tree and whether tracked files differ from it."""
    def git(*args):
        return subprocess.run(["git", "-C", str(REPO), *args], capture_output=True, text=True,
                              check=False).stdout.strip()
    return {"commit": git("rev-parse", "HEAD") or None,
            "dirty": bool(git("status", "--porcelain", "--untracked-files=no"))}


def default_output(machine: dict, started: datetime) -> Path:
    """``benchmarks/results/<UTC date>-<cpu>.json``; ``<cpu>`` the CPU model in a few words
    (host names of containers say nothing)."""
    words = re.sub(r"\((r|tm)\)|processor|cpu|@.*|\d+-core", " ", machine["cpu_model"].lower())
    slug = "-".join(re.findall(r"[a-z0-9]+", words)[:4]) or platform.node().split(".")[0]
    return BENCHMARKS / "results" / f"{started:%Y-%m-%d}-{slug}.json"


def write_json_atomic(path: Path, record: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(handle, "w") as out:
            json.dump(record, out, indent=1)
            out.write("\n")
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise


# ---------------------------------------------------------------------------------------------
# tables
# ---------------------------------------------------------------------------------------------
def number(x: float) -> str:
    """Whole numbers as they are, others with four significant digits."""
    if float(x).is_integer() and abs(x) < 1e7:
        return f"{int(x)}"
    return f"{x:.4g}"


def figures_text(record: dict) -> str:
    parts = [f"{key} {number(value)}" for key, value in record.get("figures", {}).items()]
    if "share_of" in record:
        parts.append(f"{100 * record['share_of']['share']:.1f}% of {record['share_of']['case']}")
    extra = [f"{number(v)} {u}/s" for u, v in record.get("per_second", {}).items()
             if u != record["unit"]]
    return "; ".join(extra + parts)


def row_cells(record: dict) -> list[str]:
    """The table row of a case record (:data:`COLUMNS`)."""
    unit = record["unit"]
    if "skipped" in record:
        return [record["case"], unit, "-", "-", "-", "-", "-", "skipped: " + record["skipped"]]
    return [record["case"], unit, number(record["units_per_call"][unit]), number(record["min_s"]),
            number(record["median_s"]), number(record["seconds_per_unit"].get(unit, float("nan"))),
            number(record["per_second"][unit]), figures_text(record)]


#: per call: units of work, fastest and median wall seconds; per unit of the fastest call
COLUMNS = ["case", "unit", "units/call", "min s", "median s", "s/unit", "units/s", "other figures"]


def print_table(benchmark: str, records: list[dict]) -> None:
    rows = [COLUMNS] + [row_cells(r) for r in records]
    widths = [max(len(row[k]) for row in rows) for k in range(len(COLUMNS) - 1)]
    print(f"\n{benchmark}")
    for row in rows:
        print("  ".join(cell.ljust(w) for cell, w in zip(row, widths)) + "  " + row[-1])


def markdown(record: dict) -> str:
    """The recording as Markdown: machine, versions, commit, then one table per benchmark."""
    machine = record["machine"]
    versions = ", ".join(f"{k} {v}" for k, v in record["versions"].items() if v)
    load = {when: ", ".join(f"{x:.2f}" for x in record[f"load_average_{when}"])
            for when in ("start", "end") if f"load_average_{when}" in record}
    lines = [f"Recorded {record['started_utc']} to {record.get('finished_utc', '?')} on "
             f"**{machine['description']}** ({machine['system']}), load average "
             + " and ".join(f"{value} at the {when}" for when, value in load.items())
             + f" (1, 5, 15 min); {versions}; commit "
             f"`{(record['git']['commit'] or 'unknown')[:12]}`"
             f"{' with local changes' if record['git']['dirty'] else ''}; "
             f"{'quick workloads, ' if record['quick'] else ''}up to {record['repeat']} timed "
             f"calls per case after one warm-up.", ""]
    for benchmark, result in record["benchmarks"].items():
        params = ", ".join(f"{k} {json.dumps(v)}" for k, v in result["parameters"].items())
        lines += [f"### {benchmark}", "", f"Parameters: {params}.", "",
                  "| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
        lines += ["| " + " | ".join(cell.replace("|", "\\|") for cell in row_cells(r)) + " |"
                  for r in result["cases"]]
        lines.append("")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------------
def list_benchmarks(modules) -> None:
    for name, module in modules.items():
        default = "" if getattr(module, "IN_DEFAULT_SET", True) else "  (by name only)"
        print(f"{name}: {summary_line(module)}{default}")
        print(f"    parameters: {json.dumps(module.PARAMETERS)}")
        print(f"    --quick:    {json.dumps(getattr(module, 'QUICK', {}))}")
        for case in module.cases(dict(module.PARAMETERS)):
            print(f"    {case.name} [{case.unit}]")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", metavar="NAME",
                        help="benchmarks to run (default: every one in the default set)")
    parser.add_argument("--quick", action="store_true", help="small workloads (a test's size)")
    parser.add_argument("--repeat", type=int, default=None,
                        help=f"timed calls per case after the warm-up (default {DEFAULT_REPEAT}, "
                             f"{QUICK_REPEAT} with --quick)")
    parser.add_argument("--out", type=Path, default=None, help="the JSON file to write")
    parser.add_argument("--set", dest="assignments", action="append", default=[],
                        metavar="NAME.KEY=VALUE", help="override a benchmark's parameter")
    parser.add_argument("--results", type=Path, default=None,
                        help="a finished run's output_dir, for the benchmarks that read one")
    parser.add_argument("--list", action="store_true", help="list benchmarks and cases")
    parser.add_argument("--markdown", type=Path, metavar="FILE.json",
                        help="print a recording as Markdown tables and exit")
    args = parser.parse_args(argv)
    if args.markdown:
        print(markdown(json.loads(args.markdown.read_text())))
        return 0
    modules = benchmark_modules()
    if args.list:
        list_benchmarks(modules)
        return 0
    unknown = [name for name in args.names if name not in modules]
    if unknown:
        parser.error(f"no benchmark {', '.join(unknown)}; there are {', '.join(modules)}")
    repeat = args.repeat if args.repeat is not None else QUICK_REPEAT if args.quick else DEFAULT_REPEAT
    if repeat < 1:
        parser.error(f"--repeat {repeat}: at least one timed call")
    names = args.names or [n for n, m in modules.items() if getattr(m, "IN_DEFAULT_SET", True)]
    try:  # every case is built before any is timed, so a bad parameter fails at once
        params = benchmark_parameters(modules, names, args.quick, args.assignments, args.results)
        cases = {name: modules[name].cases(params[name]) for name in names}
    except ValueError as error:
        parser.error(str(error))

    started = datetime.now(timezone.utc)
    machine = machine_record()
    record = {"schema": SCHEMA, "started_utc": started.isoformat(timespec="seconds"),
              "command": ["benchmarks/run.py", *(argv if argv is not None else sys.argv[1:])],
              "machine": machine, "load_average_start": list(os.getloadavg()),
              "versions": library_versions(), "git": git_commit(), "quick": args.quick,
              "repeat": repeat, "benchmarks": {}}
    print(machine["line"])
    for name in names:
        records = []
        for case in cases[name]:
            records.append(time_case(case, repeat))
            print(f"  {name} {case.name}: "
                  + (f"{number(records[-1]['min_s'])} s" if "min_s" in records[-1]
                     else "skipped"), file=sys.stderr, flush=True)
        add_shares(records, cases[name])
        record["benchmarks"][name] = {"summary": summary_line(modules[name]),
                                      "parameters": params[name], "cases": records}
        print_table(name, records)
    record["finished_utc"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
    record["load_average_end"] = list(os.getloadavg())
    out = args.out or default_output(machine, started)
    write_json_atomic(out, record)
    print(f"\nwrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
