"""The reproduction check compares tables cell by cell and reports each difference."""

import pandas as pd

from safeinit.pipeline.reproduce import compare_tables, main


def test_equal_tables_pass_and_a_changed_cell_is_reported(tmp_path, capsys):
    expected, result = tmp_path / "expected", tmp_path / "result"
    expected.mkdir()
    result.mkdir()
    df = pd.DataFrame({"N": [4, 4], "strategy": ["Learned", "Random"], "N_fixed=0 p_s": ["90.0", "70.5"]})
    df.to_csv(expected / "s_paper_layout.csv", index=False)
    df.to_csv(result / "s_paper_layout.csv", index=False)
    pd.DataFrame({"online_time_s": [0.1]}).to_csv(expected / "s_online_timing.csv", index=False)
    assert compare_tables(result, expected) == []
    assert main([str(result), str(expected)]) == 0
    df.loc[1, "N_fixed=0 p_s"] = "71.0"
    df.to_csv(result / "s_paper_layout.csv", index=False)
    problems = compare_tables(result, expected)
    assert problems == ["s_paper_layout.csv row 1 column 'N_fixed=0 p_s': expected '70.5', got '71.0'"]
    assert main([str(result), str(expected)]) == 1
    assert "reproduction check FAILED" in capsys.readouterr().err
    (result / "s_paper_layout.csv").unlink()
    assert "missing" in compare_tables(result, expected)[0]
