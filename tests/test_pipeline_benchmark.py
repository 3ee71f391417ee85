"""tools/pipeline.py: benchmark files and job logs of one job pair up, rules are named."""

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def pipeline():
    spec = importlib.util.spec_from_file_location("pipeline_benchmark",
                                                  ROOT / "tools" / "pipeline.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# (benchmark path, log path, rule) of jobs of today's and earlier rule layouts
JOBS = [
    ("data/v6_r4/N3/shard000", "data/v6_r4/N3/shard000", "data_shard"),
    ("evaluate/v6_r4/N3", "evaluate/v6_r4/N3", "evaluate_cells"),
    ("evaluate/v6_r4/N3/fixed1", "evaluate/v6_r4/N3/fixed1", "evaluate_cell"),
    ("train/v6_r4/N3/gbm", "train/v6_r4/N3/gbm", "train_gbm"),
    ("figures/v6_r4/N3", "figures/v6_r4/N3", "figures_n"),
    ("figures/v6_r4/N3/roc", "figures/v6_r4/N3/roc", "fig_roc"),
    ("figures/v6_r4/value_grid", "figures/v6_r4/value_grid", "fig_value_grid"),
    ("fig_protocol_study", "figures/protocol_study", "fig_protocol_study"),
    ("protocol_study/v6_r4/region", "protocol_study/v6_r4/region", "protocol_study_part"),
    ("protocol_study/tables", "protocol_study/tables", "protocol_study"),
    ("l_sweep/v6_r4/N3", "l_sweep/v6_r4/N3", "l_sweep_cells"),
    ("l_sweep_table/v6_r4", "l_sweep/v6_r4/table", "l_sweep_table"),
    ("report_table/v6_r4", "report/v6_r4_paper_layout", "report_table"),
    ("report_table_cells/v6_r4", "report/v6_r4_cells", "report_table_cells"),
    ("report_table_selectors/v6_r4", "report/v6_r4_selectors", "report_table_selectors"),
    ("train_selector/v6_r4/N3/paper_mlp", "train_selector/v6_r4/N3/paper_mlp", "train_selector"),
    ("mlflow_store", "mlflow_store", "mlflow_store"),
]


def test_benchmarks_and_logs_of_a_job_pair_up(pipeline, tmp_path):
    for k, (bench, log, _) in enumerate(JOBS):
        b = tmp_path / "benchmarks" / f"{bench}.tsv"
        b.parent.mkdir(parents=True, exist_ok=True)
        b.write_text(f"s\th:m:s\n{10.0 + k}\t0:00:10\n")
        lg = tmp_path / "logs" / f"{log}.log"
        lg.parent.mkdir(parents=True, exist_ok=True)
        lg.write_text(f"12:00:00 x: work\n12:00:01 x: timing: start-up {1.0 + k} s, body 2.0 s\n")
    for bench, log, rule in JOBS:
        assert pipeline.job_of(Path(bench + ".tsv"), "b") == pipeline.job_of(Path(log + ".log"), "l")
        assert pipeline.rule_of(Path(bench + ".tsv")) == rule
    rows = {row[0]: row for row in pipeline.summarise(tmp_path)}
    assert set(rows) == {rule for _, _, rule in JOBS}
    for k, (_, _, rule) in enumerate(JOBS):
        _, jobs, seconds, _, startup, body, share = rows[rule]
        assert (jobs, seconds, startup, body) == (1, 10.0 + k, 1.0 + k, 2.0)
        assert share == pytest.approx((1.0 + k) / (10.0 + k))


def test_the_report_names_the_machine_and_the_kernel_compile(pipeline, tmp_path, capsys):
    bench = tmp_path / "benchmarks" / "mlflow_store.tsv"
    bench.parent.mkdir(parents=True)
    bench.write_text("s\th:m:s\n3.5\t0:00:03\n")
    marker = tmp_path / "compiled.json"
    marker.write_text('{"seconds": {"a": {"x": 10.0}, "b": {"y": 20.0, "z": 5.0}}, '
                      '"wall_seconds": 26.0}')
    assert pipeline.main([str(tmp_path), "--compile-marker", str(marker)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("machine: ") and " cores, " in lines[0]
    assert "Python " in lines[0] and "numpy " in lines[0]
    assert lines[-1] == ("kernel compile before the jobs: 26.0 s wall, 35.0 s in its 2 "
                         "processes' kernels")
